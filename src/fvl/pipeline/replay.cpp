#include "fvl/pipeline/replay.hpp"

#include <chrono>

#include <fmt/format.h>

#include "fvl/core/error.hpp"

namespace fvl::pipeline {

StoreReplay::StoreReplay(const VideoInfo& video, std::vector<Track> tracks, const std::filesystem::path& frames,
                         int plan_frames)
    : video_(video), tracks_(std::move(tracks)) {
  std::vector<const Track*> mine;
  for (const Track& t : tracks_) mine.push_back(&t);
  if (mine.empty()) throw InputError(video.name, "the video has no tracks to replay");
  std::tie(first_, last_) = frame_range(mine);
  replay_.emplace(mine, video_poses(tracks_, first_, last_), first_, last_, plan_frames);
  if (!frames.empty()) {
    images_.emplace(perception::is_video_file(frames)
                        ? perception::FrameSource::from_video(frames)
                        : perception::FrameSource::from_files(perception::list_frame_images(frames), frames));
    if (images_->width() != video.width || images_->height() != video.height)
      throw InputError(frames.string(), fmt::format("the frames are {} x {}, the store's video '{}' {} x {}",
                                                    images_->width(), images_->height(), video.name, video.width,
                                                    video.height));
  }
}

std::optional<Perceived> StoreReplay::next() {
  if (stopped_) return std::nullopt;
  std::optional<OnlineFrame> f = replay_->next();
  if (!f) return std::nullopt;
  Perceived p;
  p.frame.index = delivered_++;
  p.frame.number = f->number;
  if (images_) p.frame.bgr = images_->read_number(f->number);
  p.frame.arrival = std::chrono::steady_clock::now();
  const bool flow = !f->flow.empty();
  for (std::size_t k = 0; k < f->tracks.size(); ++k) {
    LiveTrack t;
    t.id = f->tracks[k].id;
    t.box = f->tracks[k].box;
    t.filled = f->tracks[k].filled;
    if (flow) {
      t.flow = f->flow[k];
      t.filled_flow = f->filled_flow[k];
    }
    p.tracks.push_back(std::move(t));
  }
  p.pose = f->ego_pose;
  p.planned = std::move(f->planned_ego);
  return p;
}

}  // namespace fvl::pipeline
