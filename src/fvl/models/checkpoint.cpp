#include "fvl/models/checkpoint.hpp"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>
#include <tuple>

#include <zip.h>

#include <caffe2/serialize/inline_container.h>
#include <caffe2/serialize/istream_adapter.h>
#include <fmt/format.h>
#include <torch/csrc/jit/serialization/export.h>
#include <torch/csrc/jit/serialization/import.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/version.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "fvl/models/ego_model.hpp"

namespace fvl {
namespace fs = std::filesystem;
using nlohmann::json;

std::uint64_t fnv1a64(std::string_view bytes) {
  std::uint64_t h = 0xcbf29ce484222325ull;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 0x100000001b3ull;
  }
  return h;
}

namespace {

std::string hex64(std::uint64_t v) { return fmt::format("{:016x}", v); }

std::string shape_string(const std::vector<std::int64_t>& shape) {
  return fmt::format("[{}]", fmt::join(shape, ", "));
}

std::vector<std::int64_t> to_shape(torch::IntArrayRef sizes) { return {sizes.begin(), sizes.end()}; }

// The shape a header lists for a tensor, "[?]" when it lists none readable.
std::string listed_shape(const json& entry) {
  if (!entry.is_object() || !entry.contains("shape") || !entry.at("shape").is_array()) return "[?]";
  std::vector<std::int64_t> shape;
  for (const auto& v : entry.at("shape")) {
    if (!v.is_number_integer()) return "[?]";
    shape.push_back(v.get<std::int64_t>());
  }
  return shape_string(shape);
}

json tensor_list(const std::vector<std::pair<std::string, torch::Tensor>>& named) {
  json list = json::array();
  for (const auto& [name, t] : named) list.push_back({{"name", name}, {"shape", to_shape(t.sizes())}});
  return list;
}

template <class Dict>
std::vector<std::pair<std::string, torch::Tensor>> items(const Dict& dict) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  for (const auto& item : dict) out.emplace_back(item.key(), item.value());
  return out;
}

constexpr const char* kHeaderFile = "fvl.json";
constexpr const char* kTrainingFile = "training_state.pt";

void check_version(const fs::path& file, const json& header, int version) {
  // Types checked before reading: json::value throws nlohmann's type_error for a mistyped key.
  if (!header.is_object() || !header.contains("format") || !header["format"].is_string() ||
      header["format"].get<std::string>() != kCheckpointMagic)
    throw InputError(file.string(), "not an fvl checkpoint (header format is not \"fvl-checkpoint\")");
  if (!header.contains("version") || !header["version"].is_number_integer())
    throw InputError(file.string(), "corrupt checkpoint header: \"version\" is not an integer");
  const std::int64_t found = header["version"].get<std::int64_t>();
  if (found != version)
    throw InputError(file.string(),
                     fmt::format("checkpoint format version {} is not supported (this fvl reads versions 1 and {})",
                                 found, kCheckpointVersion));
}

json parse_json(const fs::path& file, const std::string& text) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {
    throw InputError(file.string(), std::string("corrupt checkpoint header: ") + e.what());
  }
}

bool is_zip(std::string_view bytes) { return bytes.size() >= 4 && bytes.substr(0, 4) == std::string_view("PK\x03\x04", 4); }

// Version 1: "fvl-checkpoint\n<json>\n" at the front of a file, leaving `in` at the payload.
json parse_v1_header(const fs::path& file, std::istream& in) {
  std::string magic;
  std::getline(in, magic);
  if (!in || magic != kCheckpointMagic)
    throw InputError(file.string(), "not an fvl checkpoint (training writes them: a PyTorch archive with "
                                    "extra/fvl.json, or a file starting with \"" + std::string(kCheckpointMagic) +
                                        "\")");
  std::string line;
  std::getline(in, line);
  // A header line must end in a newline: at the end of the file it was cut.
  if (!in || in.eof()) throw InputError(file.string(), "truncated checkpoint: the header line is incomplete");
  json header = parse_json(file, line);
  check_version(file, header, 1);
  return header;
}

// The zip's structure checked with libzip before torch's reader (miniz, not built with the
// sanitizers) sees it: every entry's claimed size must fit in the file (PyTorch stores tensors
// uncompressed; a deflated entry expands at most 1032:1), or torch would allocate what a corrupt
// directory claims (10^12 bytes) before noticing.
void check_zip_sizes(const fs::path& file, const std::string& bytes) {
  zip_error_t error;
  zip_error_init(&error);
  zip_source_t* src = zip_source_buffer_create(bytes.data(), bytes.size(), 0, &error);
  zip_t* z = src ? zip_open_from_source(src, ZIP_RDONLY | ZIP_CHECKCONS, &error) : nullptr;
  if (!z) {
    const std::string why = zip_error_strerror(&error);
    if (src) zip_source_free(src);
    zip_error_fini(&error);
    throw InputError(file.string(), "truncated or corrupt checkpoint (not a readable zip archive): " + why);
  }
  zip_error_fini(&error);
  std::unique_ptr<zip_t, decltype(&zip_discard)> guard(z, &zip_discard);
  const zip_int64_t n = zip_get_num_entries(z, 0);
  for (zip_int64_t i = 0; i < n; ++i) {
    zip_stat_t st;
    if (zip_stat_index(z, static_cast<zip_uint64_t>(i), 0, &st) != 0 || !(st.valid & ZIP_STAT_SIZE) ||
        !(st.valid & ZIP_STAT_COMP_SIZE) || st.comp_size > bytes.size() ||
        st.size > (st.comp_method == ZIP_CM_STORE ? st.comp_size : st.comp_size * 1032 + 1024))
      throw InputError(file.string(), fmt::format("corrupt checkpoint: zip entry {} claims {} bytes in a file of {}", i,
                                                  st.size, bytes.size()));
  }
}

// Version 2's header: extra/fvl.json of the zip, read without loading a tensor.
json read_v2_header(const fs::path& file, const std::string& bytes) {
  check_zip_sizes(file, bytes);
  std::istringstream in(bytes);
  try {
    caffe2::serialize::PyTorchStreamReader reader(&in);
    const std::string record = std::string("extra/") + kHeaderFile;
    if (!reader.hasRecord(record))
      throw InputError(file.string(), "not an fvl checkpoint: a PyTorch archive without extra/fvl.json (training "
                                      "writes its configuration there)");
    const auto [data, size] = reader.getRecord(record);
    json header = parse_json(file, std::string(static_cast<const char*>(data.get()), size));
    check_version(file, header, 2);
    return header;
  } catch (const c10::Error& e) {
    throw InputError(file.string(), std::string("truncated or corrupt checkpoint (not a readable zip archive): ") +
                                        e.what_without_backtrace());
  }
}

// The checksum of tensors in order: their shapes and raw bytes.
std::uint64_t tensors_checksum(const std::vector<std::pair<std::string, torch::Tensor>>& parameters,
                               const std::vector<std::pair<std::string, torch::Tensor>>& buffers) {
  std::string bytes;
  for (const auto* list : {&parameters, &buffers})
    for (const auto& [name, t] : *list) {
      const torch::Tensor c = t.detach().contiguous().cpu();
      bytes += name + shape_string(to_shape(c.sizes()));
      bytes.append(static_cast<const char*>(c.data_ptr()), c.numel() * c.element_size());
    }
  return fnv1a64(bytes);
}

// TorchScript writes attribute names into Python source: a keyword there makes a file that no
// torch.jit.load reads, so a model must not name a tensor or submodule so.
void check_name(const std::string& name, const torch::nn::Module& m) {
  static const std::set<std::string> keywords{
      "False", "None", "True", "and", "as", "assert", "async", "await", "break", "class", "continue", "def", "del",
      "elif", "else", "except", "finally", "for", "from", "global", "if", "import", "in", "is", "lambda", "nonlocal",
      "not", "or", "pass", "raise", "return", "try", "while", "with", "yield"};
  if (keywords.count(name))
    throw std::logic_error(fmt::format("{} registers '{}', a Python keyword: its checkpoint could not be read by "
                                       "torch.jit.load; rename it",
                                       m.name(), name));
}

// A TorchScript module holding `m`'s own tensors, with one submodule per child: state_dict() in
// Python then has the C++ names.
torch::jit::Module mirror(const torch::nn::Module& m, const std::shared_ptr<torch::jit::CompilationUnit>& cu) {
  std::string type = m.name();  // "fvl::RnnEd", "torch::nn::LinearImpl": an identifier for TorchScript
  for (char& c : type)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  torch::jit::Module out(c10::QualifiedName("__torch__.fvl." + type), cu, /*shouldMangle=*/true);
  for (const auto& p : m.named_parameters(/*recurse=*/false)) {
    check_name(p.key(), m);
    out.register_parameter(p.key(), p.value().detach(), false);
  }
  for (const auto& b : m.named_buffers(/*recurse=*/false)) {
    check_name(b.key(), m);
    out.register_buffer(b.key(), b.value().detach());
  }
  for (const auto& c : m.named_children()) {
    check_name(c.key(), m);
    out.register_module(c.key(), mirror(*c.value(), cu));
  }
  return out;
}

}  // namespace

std::string describe_model(const ModelConfig& c) {
  std::string s = c.display_name() + " hidden " + std::to_string(c.hidden);
  if (c.to_json().contains("arch")) s += " arch " + to_string(c.arch);  // RNN-ED's, when not the default
  if (c.to_json().contains("box_input")) s += " box input " + to_string(c.box_input);
  if (c.horizon() != Horizon{}) s += ' ' + c.text();
  return s;
}

void write_checkpoint(const fs::path& file, json header, const FutureModel& model,
                      torch::serialize::OutputArchive* training_state) {
  if (!header.contains("model")) header["model"] = model.config().to_json();
  write_module_checkpoint(file, std::move(header), model, training_state);
}

void write_module_checkpoint(const fs::path& file, json header, const torch::nn::Module& model,
                             torch::serialize::OutputArchive* training_state) {
  if (!header.contains("model")) throw std::logic_error("write_module_checkpoint: the header has no model");
  const auto params = items(model.named_parameters(/*recurse=*/true));
  const auto buffers = items(model.named_buffers(/*recurse=*/true));
  header["format"] = kCheckpointMagic;
  header["version"] = kCheckpointVersion;
  header["parameters"] = tensor_list(params);
  header["buffers"] = tensor_list(buffers);
  header["tensors_fnv1a64"] = hex64(tensors_checksum(params, buffers));
  stamp_build(header);
  torch::jit::ExtraFilesMap extra{{kHeaderFile, header.dump(1)}};
  if (training_state) {
    std::ostringstream state;
    training_state->save_to(state);
    extra[kTrainingFile] = state.str();
  }
  const torch::jit::Module root = mirror(model, std::make_shared<torch::jit::CompilationUnit>());
  std::ostringstream bytes;
  torch::jit::ExportModule(root, bytes, extra);
  write_file_atomic(file, bytes.str());
}

namespace {
// A header key of the wrong type (a number where a name or checksum string belongs) makes
// nlohmann's accessors throw json::type_error: it is a corrupt header, said so with the file.
template <class F>
auto checking_header_types(const fs::path& file, F&& read) {
  try {
    return read();
  } catch (const json::exception& e) {
    throw InputError(file.string(), std::string("corrupt checkpoint header: ") + e.what());
  }
}
json read_checkpoint_header_unchecked(const fs::path& file);
void load_model_state_unchecked(FutureModel& model, CheckpointFile& ck);
}  // namespace

json read_checkpoint_header(const fs::path& file) {
  return checking_header_types(file, [&] { return read_checkpoint_header_unchecked(file); });
}

namespace {
json read_checkpoint_header_unchecked(const fs::path& file) {
  if (!fs::exists(file)) throw InputError(file.string(), "no such checkpoint");
  std::ifstream in(file, std::ios::binary);
  if (!in) throw InputError(file.string(), "cannot open the checkpoint");
  char magic[4] = {};
  in.read(magic, 4);
  if (in.gcount() == 4 && is_zip(std::string_view(magic, 4))) {
    json header = read_v2_header(file, read_file(file));
    header.erase("tensors_fnv1a64");
    return header;
  }
  in.clear();
  in.seekg(0);
  json header = parse_v1_header(file, in);
  header.erase("payload_bytes");
  header.erase("payload_fnv1a64");
  return header;
}
}  // namespace

namespace {

// The tensors a header lists, taken by name from `have`; a missing one is an InputError.
std::vector<std::pair<std::string, torch::Tensor>> listed_tensors(const json& listed,
                                                                  const std::map<std::string, torch::Tensor>& have,
                                                                  const fs::path& file, const char* what) {
  std::vector<std::pair<std::string, torch::Tensor>> out;
  if (!listed.is_array()) return out;
  for (const auto& entry : listed) {
    const std::string name = entry.is_object() ? entry.value("name", "") : "";
    const auto it = have.find(name);
    if (it == have.end()) throw InputError(file.string(), fmt::format("checkpoint lacks the tensor of {} '{}'", what, name));
    out.emplace_back(name, it->second);
  }
  return out;
}

void read_v2(CheckpointFile& ck, const std::string& bytes) {
  ck.header = read_v2_header(ck.path, bytes);
  torch::jit::ExtraFilesMap extra{{kTrainingFile, ""}};
  torch::jit::Module root;
  try {
    std::istringstream in(bytes);
    root = torch::jit::load(in, torch::kCPU, extra);
  } catch (const c10::Error& e) {
    throw InputError(ck.path.string(), std::string("corrupt checkpoint: unreadable tensor archive: ") + e.what_without_backtrace());
  }
  std::map<std::string, torch::Tensor> params, buffers;
  for (const auto& p : root.named_parameters(/*recurse=*/true)) params.emplace(p.name, p.value);
  for (const auto& b : root.named_buffers(/*recurse=*/true)) buffers.emplace(b.name, b.value);
  ck.parameters = listed_tensors(ck.header.value("parameters", json::array()), params, ck.path, "parameter");
  ck.buffers = listed_tensors(ck.header.value("buffers", json::array()), buffers, ck.path, "buffer");
  if (hex64(tensors_checksum(ck.parameters, ck.buffers)) != ck.header.value("tensors_fnv1a64", ""))
    throw InputError(ck.path.string(), "corrupt checkpoint: the tensors' checksum does not match the header");
  ck.header.erase("tensors_fnv1a64");
  if (!extra[kTrainingFile].empty()) {
    ck.training_bytes = std::move(extra[kTrainingFile]);
    try {
      ck.training_state.load_from(ck.training_bytes.data(), ck.training_bytes.size());
    } catch (const c10::Error& e) {
      throw InputError(ck.path.string(), std::string("corrupt checkpoint: unreadable training state: ") + e.what_without_backtrace());
    }
    ck.has_training_state = true;
  }
}

void read_v1(CheckpointFile& ck, std::string bytes) {
  std::istringstream in(bytes);
  ck.header = parse_v1_header(ck.path, in);
  const auto offset = static_cast<std::size_t>(in.tellg());
  const auto expected = ck.header.value("payload_bytes", std::uint64_t{0});
  const std::size_t have = bytes.size() - offset;
  if (have != expected)
    throw InputError(ck.path.string(), fmt::format("truncated or padded checkpoint: {} bytes of tensors, the header "
                                                   "says {}",
                                                   have, expected));
  ck.training_bytes = bytes.substr(offset);
  if (hex64(fnv1a64(ck.training_bytes)) != ck.header.value("payload_fnv1a64", ""))
    throw InputError(ck.path.string(), "corrupt checkpoint: the tensors' checksum does not match the header");
  ck.header.erase("payload_bytes");
  ck.header.erase("payload_fnv1a64");
  try {
    ck.training_state.load_from(ck.training_bytes.data(), ck.training_bytes.size());
  } catch (const c10::Error& e) {
    throw InputError(ck.path.string(), std::string("corrupt checkpoint: unreadable tensor archive: ") + e.what_without_backtrace());
  }
  // Tensors p0, p1, ... and b0, ... in the order the header lists them.
  for (const auto& [prefix, listed, into] :
       {std::tuple{'p', "parameters", &ck.parameters}, std::tuple{'b', "buffers", &ck.buffers}}) {
    const json names = ck.header.value(listed, json::array());
    if (!names.is_array()) continue;
    for (std::size_t i = 0; i < names.size(); ++i) {
      const std::string name = names[i].is_object() ? names[i].value("name", "") : "";
      torch::Tensor t;
      try {
        ck.training_state.read(fmt::format("{}{}", prefix, i), t, prefix == 'b');
      } catch (const c10::Error&) {
        throw InputError(ck.path.string(), fmt::format("checkpoint lacks the tensor of {} '{}'",
                                                       prefix == 'p' ? "parameter" : "buffer", name));
      }
      into->emplace_back(name, t);
    }
  }
  ck.has_training_state = ck.header.value("kind", "") == "state";
}

}  // namespace

CheckpointFile read_checkpoint(const fs::path& file) {
  if (!fs::exists(file)) throw InputError(file.string(), "no such checkpoint");
  CheckpointFile ck;
  ck.path = file;
  std::string bytes = read_file(file);
  checking_header_types(file, [&] {
    if (is_zip(bytes))
      read_v2(ck, bytes);
    else
      read_v1(ck, std::move(bytes));
  });
  return ck;
}

namespace {
// The one place box models and the ego-motion predictor are told apart: the model kind the header
// records.
bool holds_ego_model(const json& header) {
  if (!header.is_object() || !header.contains("model")) return false;
  const json& m = header.at("model");
  return m.is_object() && m.contains("kind") && m.at("kind").is_string() &&
         m.at("kind").get<std::string>() == EgoConfig::kKind;
}
}  // namespace

ModelConfig checkpoint_model(const json& header, const fs::path& file) {
  if (!header.is_object() || !header.contains("model")) throw InputError(file.string() + ":model", "checkpoint header has no model");
  const json& m = header.at("model");
  if (holds_ego_model(header))
    throw InputError(file.string(), "checkpoint is a future ego-motion predictor, not a box model: give it as the "
                                    "ego-motion predictor (`ego_model`)");
  return checking_header_types(file, [&] { return ModelConfig::from_json(m, file.string() + ":model"); });
}

void check_model_matches(const ModelConfig& found, const ModelConfig& wanted, const fs::path& file,
                         const std::string& asked) {
  // The family's member (RNN-ED's variant), size, box input and horizon; not RNN-ED's arch, whose
  // difference on a resume the run's own check names with the run's settings (train/run.cpp).
  const bool same = found.kind == wanted.kind && found.cli_name() == wanted.cli_name() && found.hidden == wanted.hidden &&
                    found.box_input == wanted.box_input && found.horizon() == wanted.horizon();
  if (same) return;
  throw InputError(file.string(), fmt::format("checkpoint is {}, but {} was asked{}", describe_model(found), describe_model(wanted),
                                              asked.empty() ? "" : " (" + asked + ")"));
}

namespace {
void load_tensors(const std::vector<std::pair<std::string, torch::Tensor>>& into, const json& listed,
                  const std::vector<std::pair<std::string, torch::Tensor>>& saved, const fs::path& file,
                  const std::string& what, const std::string& model_name) {
  const std::string where = file.string();
  if (!listed.is_array() || listed.size() != into.size() || saved.size() != into.size()) {
    // Same configuration, other tensors: a file of another layout of the model (an older fvl).
    std::string first;
    if (listed.is_array())
      for (std::size_t i = 0; i < std::min(listed.size(), into.size()); ++i) {
        const auto& [name, dst] = into[i];
        const std::string saved_name = listed[i].is_object() ? listed[i].value("name", "") : "";
        if (saved_name == name) continue;
        first = fmt::format("; the first that differs is {} {}: '{}' {} in the checkpoint, '{}' {} in the model", what, i,
                            saved_name, listed_shape(listed[i]), name, shape_string(to_shape(dst.sizes())));
        break;
      }
    throw InputError(where, fmt::format("checkpoint has {} {}, the model {}{}: it was written by another layout of {} "
                                        "(an older fvl?); train it again",
                                        listed.is_array() ? listed.size() : 0, what, into.size(), first, model_name));
  }
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < into.size(); ++i) {
    const auto& [name, dst] = into[i];
    const auto& [saved_name, t] = saved[i];
    if (saved_name != name)
      throw InputError(where, fmt::format("checkpoint {} {} is '{}', the model's is '{}': it was written by another "
                                          "layout of {} (an older fvl?); train it again",
                                          what, i, saved_name, name, model_name));
    if (!t.sizes().equals(dst.sizes()) || t.scalar_type() != dst.scalar_type())
      throw InputError(where, fmt::format("{} '{}' is {} in the checkpoint but {} in the model", what, name,
                                          shape_string(to_shape(t.sizes())), shape_string(to_shape(dst.sizes()))));
    dst.copy_(t);
  }
}
}  // namespace

void load_model_state(FutureModel& model, CheckpointFile& ck) {
  checking_header_types(ck.path, [&] { load_model_state_unchecked(model, ck); });
}

namespace {
void load_model_state_unchecked(FutureModel& model, CheckpointFile& ck) {
  check_model_matches(checkpoint_model(ck.header, ck.path), model.config(), ck.path, "");
  const std::string name = model.config().display_name();
  load_tensors(items(model.named_parameters(true)), ck.header.value("parameters", json::array()), ck.parameters,
               ck.path, "parameter", name);
  load_tensors(items(model.named_buffers(true)), ck.header.value("buffers", json::array()), ck.buffers, ck.path,
               "buffer", name);
}
}  // namespace

void load_module_tensors(torch::nn::Module& module, CheckpointFile& ck, const std::string& model_name) {
  load_tensors(items(module.named_parameters(true)), ck.header.value("parameters", json::array()), ck.parameters,
               ck.path, "parameter", model_name);
  load_tensors(items(module.named_buffers(true)), ck.header.value("buffers", json::array()), ck.buffers, ck.path,
               "buffer", model_name);
}

std::shared_ptr<FutureModel> load_model(const fs::path& file) {
  CheckpointFile ck = read_checkpoint(file);
  const ModelConfig config = checkpoint_model(ck.header, file);
  std::shared_ptr<FutureModel> model = make_model(config);
  load_model_state(*model, ck);
  model->eval();
  return model;
}

fs::path best_checkpoint(const fs::path& run_dir) { return run_dir / "best.pt"; }

std::unique_ptr<Predictor> load_predictor(const fs::path& checkpoint) {
  fs::path file = checkpoint;
  if (fs::is_directory(checkpoint)) {
    file = best_checkpoint(checkpoint);
    if (!fs::exists(file))
      throw InputError(checkpoint.string(),
                       "not a training run folder: it has no best.pt (a training run into it writes one)");
  } else if (!fs::exists(checkpoint)) {
    throw InputError(checkpoint.string(), "no such checkpoint or training run folder");
  }
  return std::make_unique<LearnedPredictor>(load_model(file));
}

std::unique_ptr<Predictor> load_predictor(const fs::path& checkpoint, const std::string& expected_model) {
  const fs::path file = fs::is_directory(checkpoint) ? best_checkpoint(checkpoint) : checkpoint;
  if (fs::exists(file)) {
    const json header = read_checkpoint_header(file);
    const ModelConfig found = checkpoint_model(header, file);
    if (found.cli_name() != expected_model)
      throw InputError(file.string(), fmt::format("checkpoint is {}, but `models={}` was asked",
                                                  describe_model(found), expected_model));
  }
  return load_predictor(checkpoint);
}

void save_ego_model(const fs::path& file, const EgoModel& model, const json& extra) {
  json header = extra.is_object() ? extra : json::object();
  header["kind"] = "model";
  header["model"] = model.config().to_json();
  write_module_checkpoint(file, header, model);
}

bool is_ego_checkpoint(const fs::path& checkpoint) {
  const fs::path file = fs::is_directory(checkpoint) ? best_checkpoint(checkpoint) : checkpoint;
  try {
    if (!fs::exists(file)) return false;
    return holds_ego_model(read_checkpoint_header(file));
  } catch (const InputError&) {
    return false;
  }
}

std::shared_ptr<EgoPredictor> load_ego_predictor(const std::string& spec) {
  if (spec == kConstantVelocityEgoName) return std::make_shared<ConstantVelocityEgo>();
  return std::make_shared<LearnedEgo>(load_ego_model(spec));
}

std::shared_ptr<EgoModel> load_ego_model(const fs::path& checkpoint) {
  fs::path file = checkpoint;
  if (fs::is_directory(checkpoint)) {
    file = best_checkpoint(checkpoint);
    if (!fs::exists(file))
      throw InputError(checkpoint.string(), "not a training run folder: it has no best.pt (the training of an ego-motion "
                                                "predictor, `model=ego`, into it writes one)");
  } else if (!fs::exists(checkpoint)) {
    throw InputError(checkpoint.string(), "no such ego-motion predictor checkpoint or training run folder");
  }
  CheckpointFile ck = read_checkpoint(file);
  if (!ck.header.contains("model") || !ck.header.at("model").is_object())
    throw InputError(file.string() + ":model", "checkpoint header has no model");
  const json& m = ck.header.at("model");
  if (!holds_ego_model(ck.header)) {
    std::string what = m.contains("kind") && m.at("kind").is_string() ? m.at("kind").get<std::string>() : "?";
    try {
      what = describe_model(ModelConfig::from_json(m, file.string()));
    } catch (const InputError&) {
    }
    throw InputError(file.string(), fmt::format("checkpoint is {}, a box model, not a future ego-motion predictor "
                                                "(its training, `model=ego`, writes one; box models go to `model` or `checkpoints`)",
                                                what));
  }
  const EgoConfig config = EgoConfig::from_json(m, file.string() + ":model");
  auto model = std::make_shared<EgoModel>(config);
  load_module_tensors(*model, ck, config.describe());
  model->eval();
  return model;
}

}  // namespace fvl
