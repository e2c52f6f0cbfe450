// libFuzzer target: CAN-bus CSV logs (fvl::perception::read_can_csv), integrated to poses.
#include "fvl/perception/odometry.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto file = fvl::fuzz::write_input(data, size, "can.csv");
  fvl::fuzz::expect_parsed_or_input_error([&] {
    const auto records = fvl::perception::read_can_csv(file);
    fvl::perception::integrate_can(records, {records.front().time, records.front().time + 0.1, records.back().time + 1});
  });
  return 0;
}
