#include "fvl/models/registry.hpp"

#include <algorithm>
#include <stdexcept>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/text.hpp"

namespace fvl {

namespace {

// Function-local, so that registrations from other translation units' static initialisers find
// it constructed whatever their order.
std::vector<std::unique_ptr<ModelFamily>>& owned() {
  static std::vector<std::unique_ptr<ModelFamily>> families;
  return families;
}

std::vector<const ModelFamily*>& ordered() {
  static std::vector<const ModelFamily*> families;
  return families;
}

[[noreturn]] void not_of_role(const ModelFamily& f, const char* what) {
  throw std::logic_error(fmt::format("model family {} has no {}", f.kind(), what));
}

}  // namespace

void register_model_family(std::unique_ptr<ModelFamily> family) {
  if (!family) throw std::logic_error("register_model_family: null family");
  for (const auto& f : owned())
    if (f->kind() == family->kind()) throw std::logic_error("model family '" + family->kind() + "' registered twice");
  auto& list = ordered();
  list.insert(std::upper_bound(list.begin(), list.end(), family.get(),
                               [](const ModelFamily* a, const ModelFamily* b) { return a->order() < b->order(); }),
              family.get());
  owned().push_back(std::move(family));
}

const std::vector<const ModelFamily*>& model_families() { return ordered(); }

const ModelFamily* find_model_family(const std::string& kind) {
  for (const ModelFamily* f : ordered())
    if (f->kind() == kind) return f;
  return nullptr;
}

const std::string& ModelName::cli() const { return family->members().at(member).cli; }
const std::string& ModelName::display() const { return family->members().at(member).display; }

bool ModelName::in_demo() const { return family->members().at(member).in_demo; }

std::vector<ModelName> demo_models(std::vector<ModelName> models) {
  std::erase_if(models, [](const ModelName& m) { return !m.in_demo(); });
  return models;
}

std::optional<ModelName> find_model(const std::string& name) {
  const std::string l = lowercase(name);
  for (const ModelFamily* f : ordered()) {
    const auto& members = f->members();
    for (std::size_t i = 0; i < members.size(); ++i)
      if (l == members[i].cli || l == lowercase(members[i].display)) return ModelName{f, i};
  }
  return std::nullopt;
}

std::vector<ModelName> registered_models(std::initializer_list<ModelRole> roles) {
  std::vector<ModelName> out;
  for (const ModelFamily* f : ordered()) {
    if (std::find(roles.begin(), roles.end(), f->role()) == roles.end()) continue;
    for (std::size_t i = 0; i < f->members().size(); ++i) out.push_back({f, i});
  }
  return out;
}

std::vector<ModelName> streaming_models() {
  std::vector<ModelName> out;
  for (const ModelName& m : registered_models({ModelRole::Learned}))
    if (m.family->streams()) out.push_back(m);
  return out;
}

namespace {
std::vector<std::string> cli_names(const std::vector<ModelName>& models) {
  std::vector<std::string> names;
  for (const ModelName& m : models) names.push_back(m.cli());
  return names;
}
}  // namespace

std::string model_names(const std::vector<ModelName>& models) { return join_or(cli_names(models)); }
std::string model_names(const std::vector<ModelName>& models, const std::string& separator) {
  return fmt::format("{}", fmt::join(cli_names(models), separator));
}
std::string model_name_list(std::initializer_list<ModelRole> roles) { return model_names(registered_models(roles)); }
std::string model_name_list(std::initializer_list<ModelRole> roles, const std::string& separator) {
  return model_names(registered_models(roles), separator);
}

ModelConfig ModelFamily::defaults(std::size_t) const { not_of_role(*this, "learned box model"); }
std::size_t ModelFamily::member_of(const ModelConfig&) const { return 0; }
ModelInputs ModelFamily::inputs(const ModelConfig&) const { return {}; }
int ModelFamily::min_past(const ModelConfig&) const { return 0; }
void ModelFamily::write_keys(const ModelConfig&, nlohmann::json&) const {}
void ModelFamily::read_keys(ModelConfig&, const nlohmann::json&, const std::string&) const {}
std::shared_ptr<FutureModel> ModelFamily::make(const ModelConfig&) const { not_of_role(*this, "learned box model"); }
std::shared_ptr<Predictor> ModelFamily::make_baseline(std::size_t) const { not_of_role(*this, "baseline predictor"); }

}  // namespace fvl
