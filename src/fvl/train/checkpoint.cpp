#include "fvl/train/checkpoint.hpp"

#include <algorithm>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/train/checkpoint_file.hpp"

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

// Reads "fvl-checkpoint\n<json>\n" from the front of a file, leaving `in` at the payload.
json parse_header(const fs::path& file, std::istream& in) {
  std::string magic;
  std::getline(in, magic);
  if (!in || magic != kCheckpointMagic)
    throw InputError(file.string(), "not an fvl checkpoint (fvl train writes them; the file does not start with \"" +
                                        std::string(kCheckpointMagic) + "\")");
  std::string line;
  std::getline(in, line);
  // A header line must end in a newline: at the end of the file it was cut.
  if (!in || in.eof()) throw InputError(file.string(), "truncated checkpoint: the header line is incomplete");
  json header;
  try {
    header = json::parse(line);
  } catch (const json::exception& e) {
    throw InputError(file.string(), std::string("corrupt checkpoint header: ") + e.what());
  }
  if (!header.is_object() || header.value("format", "") != kCheckpointMagic)
    throw InputError(file.string(), "not an fvl checkpoint (header format is not \"fvl-checkpoint\")");
  const int version = header.value("version", 0);
  if (version != kCheckpointVersion)
    throw InputError(file.string(), fmt::format("checkpoint format version {} is not supported (this fvl reads version {})",
                                                version, kCheckpointVersion));
  return header;
}

}  // namespace

std::string describe_model(const ModelConfig& c) {
  std::string s = c.display_name() + " hidden " + std::to_string(c.hidden);
  if (c.past != 10 || c.future != 10) s += fmt::format(" past {} future {}", c.past, c.future);
  return s;
}

void write_checkpoint(const fs::path& file, json header, torch::serialize::OutputArchive& archive) {
  std::ostringstream payload_stream;
  archive.save_to(payload_stream);
  const std::string payload = payload_stream.str();
  header["format"] = kCheckpointMagic;
  header["version"] = kCheckpointVersion;
  header["payload_bytes"] = payload.size();
  header["payload_fnv1a64"] = hex64(fnv1a64(payload));
  std::string bytes = std::string(kCheckpointMagic) + "\n" + header.dump() + "\n";
  bytes += payload;
  write_file_atomic(file, bytes);
}

json read_checkpoint_header(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw InputError(file.string(), fs::exists(file) ? "cannot open the checkpoint" : "no such checkpoint");
  json header = parse_header(file, in);
  header.erase("payload_bytes");
  header.erase("payload_fnv1a64");
  return header;
}

CheckpointFile read_checkpoint(const fs::path& file) {
  if (!fs::exists(file)) throw InputError(file.string(), "no such checkpoint");
  const std::string bytes = read_file(file);
  std::istringstream in(bytes);
  CheckpointFile ck;
  ck.path = file;
  ck.header = parse_header(file, in);
  const auto offset = static_cast<std::size_t>(in.tellg());
  const auto expected = ck.header.value("payload_bytes", std::uint64_t{0});
  const std::size_t have = bytes.size() - offset;
  if (have != expected)
    throw InputError(file.string(), fmt::format("truncated or padded checkpoint: {} bytes of tensors, the header says {}",
                                                have, expected));
  ck.payload = bytes.substr(offset);
  if (hex64(fnv1a64(ck.payload)) != ck.header.value("payload_fnv1a64", ""))
    throw InputError(file.string(), "corrupt checkpoint: the tensors' checksum does not match the header");
  ck.header.erase("payload_bytes");
  ck.header.erase("payload_fnv1a64");
  try {
    ck.archive.load_from(ck.payload.data(), ck.payload.size());
  } catch (const c10::Error& e) {
    throw InputError(file.string(), std::string("unreadable tensor archive: ") + e.what_without_backtrace());
  }
  return ck;
}

ModelConfig checkpoint_model(const json& header, const fs::path& file) {
  if (!header.contains("model")) throw InputError(file.string() + ":model", "checkpoint header has no model");
  return ModelConfig::from_json(header.at("model"), file.string() + ":model");
}

void check_model_matches(const ModelConfig& found, const ModelConfig& wanted, const fs::path& file,
                         const std::string& asked) {
  const bool same = found.kind == wanted.kind && (found.kind != "rnn_ed" || found.variant == wanted.variant) &&
                    found.hidden == wanted.hidden && found.past == wanted.past && found.future == wanted.future;
  if (same) return;
  throw InputError(file.string(), fmt::format("checkpoint is {}, but {} was asked{}", describe_model(found), describe_model(wanted),
                                              asked.empty() ? "" : " (" + asked + ")"));
}

void save_model_state(const FutureModel& model, json& header, torch::serialize::OutputArchive& archive) {
  const auto params = items(model.named_parameters(/*recurse=*/true));
  const auto buffers = items(model.named_buffers(/*recurse=*/true));
  header["model"] = model.config().to_json();
  header["parameters"] = tensor_list(params);
  header["buffers"] = tensor_list(buffers);
  for (std::size_t i = 0; i < params.size(); ++i) archive.write(fmt::format("p{}", i), params[i].second.detach());
  for (std::size_t i = 0; i < buffers.size(); ++i)
    archive.write(fmt::format("b{}", i), buffers[i].second.detach(), /*is_buffer=*/true);
}

namespace {
void load_tensors(const std::vector<std::pair<std::string, torch::Tensor>>& into, const json& listed, char prefix,
                  CheckpointFile& ck, const std::string& what, const std::string& model_name) {
  const std::string where = ck.path.string();
  if (!listed.is_array() || listed.size() != into.size()) {
    // Same configuration, other tensors: a file of another layout of the model (an older fvl).
    std::string first;
    if (listed.is_array())
      for (std::size_t i = 0; i < std::min(listed.size(), into.size()); ++i) {
        const auto& [name, dst] = into[i];
        const std::string saved = listed[i].is_object() ? listed[i].value("name", "") : "";
        if (saved == name) continue;
        first = fmt::format("; the first that differs is {} {}: '{}' {} in the checkpoint, '{}' {} in the model", what, i,
                            saved, listed_shape(listed[i]), name, shape_string(to_shape(dst.sizes())));
        break;
      }
    throw InputError(where, fmt::format("checkpoint has {} {}, the model {}{}: it was written by another layout of {} "
                                        "(an older fvl?); train it again",
                                        listed.is_array() ? listed.size() : 0, what, into.size(), first, model_name));
  }
  torch::NoGradGuard no_grad;
  for (std::size_t i = 0; i < into.size(); ++i) {
    const auto& [name, dst] = into[i];
    const std::string saved_name = listed[i].value("name", "");
    if (saved_name != name)
      throw InputError(where, fmt::format("checkpoint {} {} is '{}', the model's is '{}': it was written by another "
                                          "layout of {} (an older fvl?); train it again",
                                          what, i, saved_name, name, model_name));
    torch::Tensor t;
    try {
      ck.archive.read(fmt::format("{}{}", prefix, i), t, prefix == 'b');
    } catch (const c10::Error&) {
      throw InputError(where, fmt::format("checkpoint lacks the tensor of {} '{}'", what, name));
    }
    if (!t.sizes().equals(dst.sizes()) || t.scalar_type() != dst.scalar_type())
      throw InputError(where, fmt::format("{} '{}' is {} in the checkpoint but {} in the model", what, name,
                                          shape_string(to_shape(t.sizes())), shape_string(to_shape(dst.sizes()))));
    dst.copy_(t);
  }
}
}  // namespace

void load_model_state(FutureModel& model, CheckpointFile& ck) {
  check_model_matches(checkpoint_model(ck.header, ck.path), model.config(), ck.path, "");
  const std::string name = model.config().display_name();
  load_tensors(items(model.named_parameters(true)), ck.header.value("parameters", json::array()), 'p', ck,
               "parameter", name);
  load_tensors(items(model.named_buffers(true)), ck.header.value("buffers", json::array()), 'b', ck, "buffer", name);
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
                       "not a training run folder: it has no best.pt (fvl train --out " + checkpoint.string() +
                           " writes one)");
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
      throw InputError(file.string(), fmt::format("checkpoint is {}, but --models {} was asked",
                                                  describe_model(found), expected_model));
  }
  return load_predictor(checkpoint);
}

}  // namespace fvl
