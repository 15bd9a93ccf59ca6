// Host build of the rover firmware's protocol (tests only): the robot on stdin/stdout.
//
//   g++ -std=c++11 -O1 -Wall -Wextra -o rover_host ../protocol.cpp host_main.cpp
//   ./rover_host [--caps fw] [--time-scale 1] [--ranges 700,700,500,500]
//
// stdin/stdout are the serial line (the test connects them to a pty master, so the Python driver
// opens the slave like /dev/ttyUSB0). Each executed request and each motor change is logged on
// stderr ("EXEC <n> <seq>", "DRIVE <left> <right> <ms since start>") for the test to check.
// --time-scale K runs the clock K times faster (drives end sooner; the logic is unchanged).
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <chrono>

#include "../protocol.h"

namespace {

class HostHal : public rover::Hal {
 public:
  HostHal(double scale, const long* ranges) : scale_(scale), t0_(std::chrono::steady_clock::now()) {
    for (int i = 0; i < 4; ++i) ranges_[i] = ranges[i];
  }
  void drive(int left, int right) override {
    fprintf(stderr, "DRIVE %d %d %lu\n", left, right, static_cast<unsigned long>(millis()));
  }
  void read(rover::Sensors& s) override {
    for (int i = 0; i < 4; ++i) s.range_mm[i] = ranges_[i];
    s.collision = false;
  }
  uint32_t millis() override {
    auto dt = std::chrono::steady_clock::now() - t0_;
    double ms = std::chrono::duration<double, std::milli>(dt).count() * scale_;
    return static_cast<uint32_t>(ms);
  }

 private:
  double scale_;
  std::chrono::steady_clock::time_point t0_;
  long ranges_[4];
};

void write_all(const char* p, size_t n) {
  while (n > 0) {
    ssize_t k = write(1, p, n);
    if (k <= 0) exit(0);  // the line is gone
    p += k;
    n -= static_cast<size_t>(k);
  }
}

}  // namespace

int main(int argc, char** argv) {
  const char* caps = "fw";
  double scale = 1.0;
  long ranges[4] = {700, 700, 500, 500};
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!strcmp(argv[i], "--caps")) caps = argv[i + 1];
    if (!strcmp(argv[i], "--time-scale")) scale = atof(argv[i + 1]);
    if (!strcmp(argv[i], "--ranges"))
      sscanf(argv[i + 1], "%ld,%ld,%ld,%ld", &ranges[0], &ranges[1], &ranges[2], &ranges[3]);
  }
  HostHal hal(scale, ranges);
  rover::Protocol proto(hal, caps);
  char out[2 * rover::kMaxReply];
  char buf[256];
  uint32_t executed = 0;
  struct pollfd pfd = {0, POLLIN, 0};
  for (;;) {
    size_t n = proto.poll(out, sizeof out);
    if (n) write_all(out, n);
    if (::poll(&pfd, 1, 1) < 0) return 1;
    if (!(pfd.revents & (POLLIN | POLLHUP))) continue;
    ssize_t got = read(0, buf, sizeof buf);
    if (got <= 0) return 0;  // end of the line: exit
    for (ssize_t i = 0; i < got; ++i) {
      n = proto.feed(buf[i], out, sizeof out);
      if (proto.executed() != executed) {
        executed = proto.executed();
        fprintf(stderr, "EXEC %lu %u\n", static_cast<unsigned long>(executed), proto.last_seq());
      }
      if (n) write_all(out, n);
    }
  }
}
