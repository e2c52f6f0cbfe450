#include "fvl/train/run.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <random>
#include <set>

#include <fmt/format.h>
#include <torch/torch.h>

#include "fvl/core/error.hpp"
#include "fvl/core/io.hpp"
#include "fvl/core/random.hpp"
#include "fvl/core/lock.hpp"
#include "fvl/core/setting.hpp"
#include "fvl/core/stop.hpp"
#include "fvl/core/version.hpp"
#include "fvl/models/checkpoint.hpp"
#include "fvl/models/checkpoint_file.hpp"
#include "fvl/eval/calibration.hpp"

namespace fvl {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

void seeded_shuffle(auto& v, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  portable_shuffle(v.begin(), v.end(), rng);
}

// Distinct streams of randomness for the validation split and the window sample.
constexpr std::uint64_t kValSplitStream = 0x76616c5f73706c74ull;
constexpr std::uint64_t kSampleStream = 0x73616d706c655f77ull;

void hash_tensor(std::uint64_t& h, const torch::Tensor& t) {
  if (!t.defined()) {
    h = (h ^ 0xffu) * 0x100000001b3ull;
    return;
  }
  const torch::Tensor c = t.contiguous();
  const std::string_view bytes(static_cast<const char*>(c.data_ptr()), c.numel() * c.element_size());
  h = (h ^ fnv1a64(bytes)) * 0x100000001b3ull;
}

void hash_batch(std::uint64_t& h, const WindowBatch& b) {
  for (const auto* t : {&b.past_boxes, &b.past_flow, &b.planned_ego, &b.past_ego, &b.future_boxes, &b.image_size})
    hash_tensor(h, *t);
}

torch::Tensor cat_defined(const torch::Tensor& a, const torch::Tensor& b) {
  return a.defined() && b.defined() ? torch::cat({a, b}) : torch::Tensor();
}

std::vector<Window> sample_windows(std::vector<Window> w, std::int64_t max, std::uint64_t seed) {
  if (max <= 0 || static_cast<std::int64_t>(w.size()) <= max) return w;
  seeded_shuffle(w, seed);
  w.resize(static_cast<std::size_t>(max));
  std::sort(w.begin(), w.end(), [](const Window& a, const Window& b) {
    return a.track != b.track ? a.track < b.track : a.start < b.start;
  });
  return w;
}

}  // namespace

json TrainDataOptions::to_json() const {
  json j = {{"past", spec.past},     {"future", spec.future},         {"stride", spec.stride},
            {"val_fraction", val_fraction}, {"max_windows", max_windows}, {"flip", flip}};
  // Only when not the paper's planned E, so the configurations of earlier runs still compare equal.
  if (ego != EgoSource::Planned) j["ego"] = to_string(ego);
  if (!ego_model.empty()) j["ego_model"] = ego_model;
  return j;
}

TrainDataOptions TrainDataOptions::from_json(const json& j, const std::string& where) {
  TrainDataOptions o;
  try {
    o.spec.past = j.at("past").get<int>();
    o.spec.future = j.at("future").get<int>();
    o.spec.stride = j.at("stride").get<int>();
    o.val_fraction = j.at("val_fraction").get<double>();
    o.max_windows = j.at("max_windows").get<std::int64_t>();
    o.flip = j.at("flip").get<bool>();
    o.ego = parse_ego_source(j.value("ego", "planned"), where + ":ego");
    o.ego_model = j.value("ego_model", "");
  } catch (const json::exception& e) {
    throw InputError(where, std::string("bad data options: ") + e.what());
  }
  return o;
}

json TrainingData::summary() const {
  return {{"train_videos", train_videos}, {"val_videos", val_videos}, {"train_windows", train_windows},
          {"val_windows", val_windows},   {"fingerprint", fingerprint}};
}

std::vector<std::string> choose_validation_videos(const std::vector<std::string>& window_videos, double fraction,
                                                  std::uint64_t seed) {
  std::map<std::string, std::int64_t> count;
  for (const auto& v : window_videos) ++count[v];
  std::vector<std::string> names;
  for (const auto& [name, n] : count) names.push_back(name);
  const std::size_t n = names.size();
  if (fraction <= 0 || n < 2) return {};
  // Videos differ wildly in length (KITTI: 40 to 4,000 windows), so the share is counted in
  // windows: whole videos in a seeded order, each taken while the total stays within 1.5x the
  // target share, until the share is reached (as few videos as that takes: the scenes a model
  // learns from matter more than their window count).
  const double target = fraction * static_cast<double>(window_videos.size()), bound = 1.5 * target;
  seeded_shuffle(names, seed ^ kValSplitStream);
  std::vector<std::string> chosen;
  std::int64_t taken = 0;
  for (const auto& name : names) {
    if (chosen.size() + 1 >= n) break;
    if (static_cast<double>(taken + count[name]) <= bound) {
      chosen.push_back(name);
      taken += count[name];
      if (static_cast<double>(taken) >= target) break;
    }
  }
  if (chosen.empty()) {  // every video is above the bound: the smallest one
    chosen.push_back(*std::min_element(names.begin(), names.end(), [&](const auto& a, const auto& b) {
      return count[a] != count[b] ? count[a] < count[b] : a < b;
    }));
  }
  std::sort(chosen.begin(), chosen.end());
  return chosen;
}

WindowBatch flip_horizontal(const WindowBatch& b) {
  WindowBatch f = b;
  const torch::Tensor width = b.image_size.select(1, 0).to(torch::kFloat).view({-1, 1});
  f.past_boxes = b.past_boxes.clone();
  f.past_boxes.select(2, 0).copy_(width - b.past_boxes.select(2, 0));
  f.future_boxes = b.future_boxes.clone();
  f.future_boxes.select(2, 0).copy_(width - b.future_boxes.select(2, 0));
  if (b.past_flow.defined()) {
    // [B, tau, rows, cols, (u, v)]: mirror the columns, negate u.
    const auto sizes = b.past_flow.sizes();
    torch::Tensor flow = b.past_flow.reshape({sizes[0], sizes[1], kFlowGrid, kFlowGrid, 2}).flip({3});
    flow.select(4, 0).neg_();
    f.past_flow = flow.reshape(sizes);
  }
  const auto mirror_ego = [](const torch::Tensor& e) {
    if (!e.defined()) return e;
    torch::Tensor m = e.clone();
    m.select(2, 0).neg_();  // yaw
    m.select(2, 2).neg_();  // z
    return m;
  };
  f.planned_ego = mirror_ego(b.planned_ego);
  f.past_ego = mirror_ego(b.past_ego);
  return f;
}

void check_model_inputs(const ModelConfig& config, const WindowBatch& batch, const std::string& where) {
  const bool past_ego = config.reads_past_ego();
  const bool flow = config.reads_flow();
  const bool ego = config.reads_planned_ego() || past_ego;
  const std::string name = config.display_name();
  if (flow && !batch.has_flow())
    throw InputError(where, name + " needs the flow feature O, but not every track here has flow (train RNN-ED-X or "
                                   "RNN-ED-XE, or extract flow into a track store)");
  if (ego && (!batch.has_ego() || (past_ego && !batch.past_ego.defined())))
    throw InputError(where, name + " needs the ego-motion E, but not every track here has ego poses (train RNN-ED-X "
                                   "or RNN-ED-XO, or use data with poses: KITTI with oxts, a track store with "
                                   "ego_motion)");
}

TrainingData prepare_training_data(const TrackSet& set, const TrainDataOptions& options, std::uint64_t seed,
                                   const std::string& where) {
  TrainingData data;
  const TrackSet train_side = set.subset(Split::Train);
  if (train_side.tracks.empty())
    throw InputError(where, fmt::format("no tracks on the train side of the split ({} videos, {} tracks in all); "
                                        "training uses the train videos only",
                                        set.videos.size(), set.tracks.size()));
  const std::vector<Window> windows = make_windows(train_side.tracks, options.spec);
  std::vector<std::string> videos;
  for (const Window& w : windows) videos.push_back(train_side.tracks[static_cast<std::size_t>(w.track)].video);
  if (windows.empty())
    throw InputError(where, fmt::format("the {} train tracks give no window of {} past + {} future consecutive frames",
                                        train_side.tracks.size(), options.spec.past, options.spec.future));
  data.val_videos = choose_validation_videos(videos, options.val_fraction, seed);
  const std::set<std::string> val_set(data.val_videos.begin(), data.val_videos.end());
  std::vector<Window> train_w, val_w;
  std::set<std::string> train_videos;
  for (const Window& w : windows) {
    const std::string& video = train_side.tracks[static_cast<std::size_t>(w.track)].video;
    if (val_set.count(video)) {
      val_w.push_back(w);
    } else {
      train_w.push_back(w);
      train_videos.insert(video);
    }
  }
  data.train_videos.assign(train_videos.begin(), train_videos.end());
  train_w = sample_windows(std::move(train_w), options.max_windows, seed ^ kSampleStream);
  val_w = sample_windows(std::move(val_w), options.max_windows, (seed ^ kSampleStream) + 1);
  data.train_windows = static_cast<std::int64_t>(train_w.size());
  data.val_windows = static_cast<std::int64_t>(val_w.size());
  data.train = make_batch(train_side.tracks, train_w, options.spec);
  if (!val_w.empty()) data.val = make_batch(train_side.tracks, val_w, options.spec);
  if (options.ego != EgoSource::Planned) {
    std::shared_ptr<EgoPredictor> ego;
    if (options.ego == EgoSource::Predicted) {
      if (options.ego_model.empty()) throw InputError(setting("ego", "predicted"), "needs an ego-motion predictor (`ego_model=FILE`)");
      ego = load_ego_predictor(options.ego_model);
    }
    data.train = with_ego_source(data.train, options.ego, ego.get(), options.spec.future);
    if (!val_w.empty()) data.val = with_ego_source(data.val, options.ego, ego.get(), options.spec.future);
  }
  if (options.flip) {
    const WindowBatch mirrored = flip_horizontal(data.train);
    WindowBatch both;
    both.past_boxes = cat_defined(data.train.past_boxes, mirrored.past_boxes);
    both.past_flow = cat_defined(data.train.past_flow, mirrored.past_flow);
    both.planned_ego = cat_defined(data.train.planned_ego, mirrored.planned_ego);
    both.past_ego = cat_defined(data.train.past_ego, mirrored.past_ego);
    both.future_boxes = cat_defined(data.train.future_boxes, mirrored.future_boxes);
    both.image_size = cat_defined(data.train.image_size, mirrored.image_size);
    data.train = std::move(both);
  }
  std::uint64_t h = 0xcbf29ce484222325ull;
  hash_batch(h, data.train);
  hash_batch(h, data.val);
  data.fingerprint = fmt::format("{:016x}", h);
  return data;
}

json RunConfig::to_json() const {
  return {{"format", "fvl-train-run"}, {"version", 1},
          {"data", data},              {"data_filter", data_filter}, {"model", model.to_json()},
          {"train", train.to_json()},  {"windows", data_options.to_json()}, {"init", init}};
}

RunConfig RunConfig::from_json(const json& j, const std::string& where) {
  if (!j.is_object() || j.value("format", "") != "fvl-train-run")
    throw InputError(where, "not an fvl training run configuration (format is not \"fvl-train-run\")");
  RunConfig c;
  try {
    c.data = j.at("data").get<std::string>();
    c.data_filter = j.value("data_filter", json::object());
    c.model = ModelConfig::from_json(j.at("model"), where + ":model");
    c.train = TrainOptions::from_json(j.at("train"), where + ":train");
    c.data_options = TrainDataOptions::from_json(j.at("windows"), where + ":windows");
    c.init = j.value("init", "");
  } catch (const json::exception& e) {
    throw InputError(where, std::string("bad run configuration: ") + e.what());
  }
  return c;
}

json read_run_json(const fs::path& dir) {
  const fs::path file = dir / "config.json";
  if (!fs::exists(file))
    throw InputError(dir.string(), "not a training run folder: it has no config.json (a training run writes one into its `out`)");
  try {
    return json::parse(read_file(file));
  } catch (const json::exception& e) {
    throw InputError(file.string(), std::string("not valid JSON: ") + e.what());
  }
}

RunConfig read_run_config(const fs::path& dir) {
  return RunConfig::from_json(read_run_json(dir), (dir / "config.json").string());
}

namespace {

json run_record(const RunConfig& config, const TrainingData& data) {
  json j = config.to_json();
  j["data_summary"] = data.summary();
  return j;
}

// What a resumed run must share with the run that wrote the checkpoint: all but the epoch count.
void check_same_run(const json& saved, const json& now, const fs::path& file) {
  const auto strip = [](json j) {
    if (j.contains("train")) j["train"].erase("epochs");
    return j;
  };
  const json a = strip(saved), b = strip(now);
  for (const char* key : {"data", "data_filter", "model", "train", "windows", "init"}) {
    if (a.value(key, json()) != b.value(key, json()))
      throw InputError(file.string(), fmt::format("the run was started with {} {}, but {} was asked now; a resumed run "
                                                  "keeps its settings",
                                                  key, a.value(key, json()).dump(), b.value(key, json()).dump()));
  }
  const json& da = a.value("data_summary", json());
  const json& db = b.value("data_summary", json());
  if (da != db)
    throw InputError(file.string(),
                     fmt::format("the data changed since the run started ({} training windows of videos {} then, {} of "
                                 "{} now, fingerprint {} then, {} now)",
                                 da.value("train_windows", 0), da.value("train_videos", json::array()).dump(),
                                 db.value("train_windows", 0), db.value("train_videos", json::array()).dump(),
                                 da.value("fingerprint", ""), db.value("fingerprint", "")));
}

const char* const kRunFiles[] = {"last.pt", "best.pt", "config.json", "loss.csv", "loss.png", "val_error.png"};

}  // namespace

FolderRun train_in_folder(const fs::path& dir, const json& record, std::span<const char* const> files,
                          const RunControl& control, EpochTrainer& trainer, const std::function<void()>& check_resumed) {
  const fs::path last = dir / "last.pt", best = dir / "best.pt";
  // Data-parallel: rank 0 alone writes the folder; the others train the same replica.
  const bool writer = !control.collective || control.collective->rank() == 0;
  std::optional<OutputLock> lock;
  if (writer) {
    lock.emplace(dir);
    remove_stale_temp_files(dir);
  }
  if (!control.resume && writer && (fs::exists(last) || fs::exists(best))) {
    if (!control.overwrite) {
      std::string done;
      try {
        const json h = read_checkpoint_header(last);
        done = fmt::format(" (epoch {} of {})", h.value("epoch", 0), h.value("train", json()).value("epochs", 0));
      } catch (const InputError&) {
      }
      throw InputError(dir.string(), "already holds a training run" + done +
                                           ": continue it (`resume`) or start it over (`overwrite`)");
    }
    for (const char* f : files) fs::remove(dir / f);
  }
  FolderRun result;
  if (control.resume) {
    if (!fs::exists(last))
      throw InputError(last.string(), "nothing to resume: the folder has no last.pt (start the run without `resume`)");
    const int epochs = trainer.epochs();
    const json saved = trainer.restore_state(last);
    check_same_run(saved, record, last);
    if (check_resumed) check_resumed();
    if (epochs < trainer.epoch())
      throw InputError(last.string(), fmt::format("the run has done {} epochs already, more than `epochs={}`",
                                                  trainer.epoch(), epochs));
    trainer.set_epochs(epochs);
    result.resumed_from = trainer.epoch();
  }
  // After the restore, so every replica starts from rank 0's state (equal already, bit for bit).
  trainer.distribute(control.collective);
  if (writer) {
    write_result_json(dir / "config.json", record);
    // A kill between an epoch's last.pt and its loss curve leaves the curve an epoch behind, and
    // a run killed so in its final epoch has no epoch left to rewrite it: the checkpoint's history
    // is the truth, so the curve is rewritten from it.
    if (control.resume) trainer.write_curves(dir);
  }
  int session_epochs = 0;
  while (trainer.epoch() < trainer.epochs() && (control.stop_after == 0 || session_epochs < control.stop_after)) {
    try {
      trainer.train_epoch();
    } catch (const Stopped& e) {
      // The files of the last finished epoch are whole (each written atomically after it).
      if (!writer || !fs::exists(last))
        throw Stopped(e.signal(), fmt::format("{}; no epoch had finished: run the same command again", e.what()));
      throw Stopped(e.signal(), fmt::format("{}; {} holds epoch {} of {}, which a resumed run continues from",
                                            e.what(), last.string(), trainer.epoch(), trainer.epochs()));
    }
    ++session_epochs;
    if (!writer) continue;
    if (trainer.improved()) trainer.save_model(best, record);
    trainer.save_state(last, record);
    trainer.write_curves(dir);
  }
  // Ranks end together: rank 0's last checkpoint is complete before any rank reports success.
  if (control.collective) control.collective->barrier("the barrier at the end of training");
  result.epochs = trainer.epoch();
  return result;
}

json set_run_spread(const fs::path& dir, const WindowBatch& val, double spread, kernels::Precision precision,
                    std::uint64_t seed) {
  const OutputLock lock(dir);
  const fs::path best = dir / "best.pt";
  CheckpointFile ck = read_checkpoint(best);
  const std::shared_ptr<FutureModel> model = make_model(checkpoint_model(ck.header, best));
  load_model_state(*model, ck);
  model->set_precision(precision);
  json chosen;
  if (spread > 0) {
    chosen = {{"spread", spread}, {"given", true}};
  } else {
    SpreadCalibrationOptions options;
    options.seed = seed;
    const SpreadCalibration c = calibrate_spread(*model, val, options);
    chosen = c.to_json();
    spread = c.spread;
  }
  model->set_spread(spread);
  json header = ck.header;
  header.erase("model");  // written anew from the model, with its spread
  header["calibration"] = chosen;
  write_checkpoint(best, std::move(header), *model);
  return chosen;
}

RunResult train_run(const fs::path& dir, const RunConfig& config, const TrainingData& data, const RunControl& control,
                    const ModelFactory& factory) {
  const json record = run_record(config, data);
  // (A resumed run checks its model against the checkpoint first: that error says more.)
  if (!control.resume) check_model_inputs(config.model, data.train, config.data);
  torch::manual_seed(config.train.seed);
  std::shared_ptr<FutureModel> model = factory(config.model);
  if (!control.resume && !config.init.empty()) {
    const fs::path init = fs::is_directory(config.init) ? best_checkpoint(config.init) : fs::path(config.init);
    if (!fs::exists(init)) throw InputError(init.string(), "no such checkpoint to start from (`init`)");
    CheckpointFile ck = read_checkpoint(init);
    load_model_state(*model, ck);
  }
  Trainer trainer(model, config.train, data.train, data.val);
  const FolderRun run = train_in_folder(dir, record, kRunFiles, control, trainer,
                                        [&] { check_model_inputs(config.model, data.train, config.data); });
  RunResult result;
  result.resumed_from = run.resumed_from;
  result.all_reduce_seconds = trainer.all_reduce_seconds();
  result.all_reduce_steps = trainer.all_reduce_steps();
  result.gradient_buckets = trainer.gradient_buckets();
  result.gradient_bytes = trainer.gradient_bytes();
  result.epochs = trainer.epoch();
  result.best_epoch = trainer.best_epoch();
  if (const EpochStats* b = trainer.best()) result.best = *b;
  result.model = trainer.model_ptr();
  return result;
}

}  // namespace fvl
