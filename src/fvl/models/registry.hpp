#pragma once
// The model registry: every model family describes itself once, in its own file pair, and
// registers at start-up; the CLI, the demo, evaluation, prediction and the benchmarks list the
// models from here, never by name.
//
// A family is a set of members that share one implementation (RNN-ED's X, XE, XO, XOE; Conv1D
// alone; the baselines Linear and ConstAccel). It says:
//   - its kind (the "kind" a checkpoint records, unique), its role, where it comes in lists;
//   - each member's names: the CLI name (`--model`, `--models`, a run folder's name) and the
//     table row name;
//   - for learned box models: the inputs a configuration reads, its fewest past frames, its own
//     configuration keys (to and from JSON), its defaults (Conv1D's width is Yagi's) and its
//     factory; the model it makes says whether it streams (FutureModel::streaming());
//   - for baselines: the predictor.
//
// Adding a model: a file pair models/<name>.{hpp,cpp}; in the .cpp a ModelFamily subclass and
//   const RegisterModelFamily<MyFamily> my_family_registered;
// (a name of its own: the layer compiles in unity batches, src/CMakeLists.txt) and its test. fvl links the models layer whole, so no registration is dropped by the linker.

#include <cstddef>
#include <initializer_list>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fvl/models/model.hpp"

namespace fvl {

/// What a family's members are.
enum class ModelRole {
  Baseline,   ///< a box predictor with nothing to train or load (Linear, ConstAccel)
  Learned,    ///< a learned box model: a FutureModel, trained by fvl train, read from checkpoints
  EgoMotion,  ///< the future ego-motion predictor: trained by fvl train, feeds the -E models
};

/// The inputs a box predictor reads beside the past boxes X.
struct ModelInputs {
  bool flow = false;         ///< O
  bool planned_ego = false;  ///< the planned future ego-motion E (RNN-ED-XE/XOE)
  bool past_ego = false;     ///< the past ego-motion (Conv1D)
};

class ModelFamily {
 public:
  struct Member {
    std::string cli;      ///< "xoe", "conv1d", "linear"
    std::string display;  ///< "RNN-ED-XOE", "Conv1D", "Linear"
    /// Trained (3 seeds) and shown by fvl demo; false keeps a member's trainings out of its hour.
    bool in_demo = true;
  };

  virtual ~ModelFamily() = default;
  /// The checkpoint header's model "kind" ("rnn_ed", "conv1d", "ego"); unique among families.
  virtual std::string kind() const = 0;
  /// Its name in text: "RNN-ED", "Conv1D", "Ego-GRU".
  virtual std::string name() const = 0;
  virtual ModelRole role() const = 0;
  /// Where the family comes in lists (help, errors, the demo's table): lower first.
  virtual int order() const = 0;
  virtual const std::vector<Member>& members() const = 0;

  // --- Learned box models (role Learned) ------------------------------------------------------------
  /// The configuration of members()[member] with the family's defaults (hidden size, the paper's
  /// tau = delta = 10).
  virtual ModelConfig defaults(std::size_t member) const;
  /// Which member `config` (of this family) is.
  virtual std::size_t member_of(const ModelConfig& config) const;
  virtual ModelInputs inputs(const ModelConfig& config) const;
  /// The fewest past frames it predicts from; 0: whole windows of tau frames only.
  virtual int min_past(const ModelConfig& config) const;
  /// The family's own keys of the configuration's JSON, beside kind, hidden, past and future.
  virtual void write_keys(const ModelConfig& config, nlohmann::json& j) const;
  /// Their reverse; an InputError naming `where`:key for a bad or missing one.
  virtual void read_keys(ModelConfig& config, const nlohmann::json& j, const std::string& where) const;
  /// An untrained model (weights from the current torch seed).
  virtual std::shared_ptr<FutureModel> make(const ModelConfig& config) const;
  /// Whether its models advance one frame at a time (their streaming_model(): models/predictor.hpp).
  virtual bool streams() const { return false; }

  // --- Baselines (role Baseline) ----------------------------------------------------------------------
  virtual std::shared_ptr<Predictor> make_baseline(std::size_t member) const;

  // --- Learned models of both roles --------------------------------------------------------------------
  /// The width (GRU hidden size, channels) fvl train gives it without --hidden.
  virtual int default_hidden() const { return 0; }
};

/// Every registered family, in order().
const std::vector<const ModelFamily*>& model_families();
/// The family of a checkpoint's model kind; null for none.
const ModelFamily* find_model_family(const std::string& kind);

/// A member of a family.
struct ModelName {
  const ModelFamily* family = nullptr;
  std::size_t member = 0;
  const std::string& cli() const;
  const std::string& display() const;
  bool in_demo() const;
};
/// The member a name means: its CLI or its table name, in any case ("xoe", "RNN-ED-XOE",
/// "Conv1D"); nullopt for none.
std::optional<ModelName> find_model(const std::string& name);
/// The members of the families of `roles`, in order.
std::vector<ModelName> registered_models(std::initializer_list<ModelRole> roles);
/// Those of `models` that fvl demo trains and shows (Member::in_demo).
std::vector<ModelName> demo_models(std::vector<ModelName> models);
/// The Learned members whose family streams().
std::vector<ModelName> streaming_models();
/// Their CLI names in prose: "conv1d, x, xe, xo or xoe".
std::string model_names(const std::vector<ModelName>& models);
/// Their CLI names joined by `separator`: "linear,constaccel" (",").
std::string model_names(const std::vector<ModelName>& models, const std::string& separator);
/// model_names of the members of `roles`.
std::string model_name_list(std::initializer_list<ModelRole> roles);
std::string model_name_list(std::initializer_list<ModelRole> roles, const std::string& separator);

/// Registers a family at static initialisation (a namespace-scope `const RegisterModelFamily<F> r;`).
void register_model_family(std::unique_ptr<ModelFamily> family);
template <class Family>
struct RegisterModelFamily {
  RegisterModelFamily() { register_model_family(std::make_unique<Family>()); }
};

}  // namespace fvl
