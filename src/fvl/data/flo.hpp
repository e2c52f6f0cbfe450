#pragma once
// Middlebury .flo files: dense flow computed elsewhere (FlowNet2, RAFT; `fvl extract` reads
// <frame stem>.flo) and the simulator's true motion field (motion/<frame>.flo, sim/simulator.hpp).
// The format: the tag "PIEH" (202021.25 as float32), int32 width, int32 height, then interleaved
// float32 (u, v) row by row, little-endian; a value above 1e9 means unknown.
//
// OpenCV reads and writes them (cv::readOpticalFlow, cv::writeOpticalFlow); around it, the checks
// it leaves out: errors name the file, the header's size must match the file's length (so a size
// whose w * h * 8 wraps around is refused before anything is allocated), and writes are atomic.

#include <filesystem>

#include <opencv2/core.hpp>

namespace fvl {

/// A .flo file as a CV_32FC2 map, values as stored (unknown ones stay above 1e9: roi pooling and
/// perception::mean_end_point_error skip them). InputError naming the file when it is missing,
/// has a bad tag, a size outside 1..100000 or one that does not match its length.
cv::Mat read_flo(const std::filesystem::path& path);

/// Writes a CV_32FC2 map, atomically; non-finite values (unknown) as 1e10, Middlebury's convention.
void write_flo(const std::filesystem::path& path, const cv::Mat& flow);

}  // namespace fvl
