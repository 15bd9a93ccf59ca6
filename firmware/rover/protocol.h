// Rover serial line protocol, version 2 -- the robot side of teachbot.robots.rover.serial.
//
// Portable C++ (no heap, no STL, no Arduino headers): the Arduino sketch (rover.ino) and the
// host test harness (host_main.cpp, compiled with the system g++ by
// tests/hardware/test_rover_firmware.py) both drive this same parser.
//
//   line = body "*" CK "\n"   CK: two hex digits, XOR of the body's bytes
//   body = CMD " " SEQ { " " ARG }
//
//   H seq                    -> OK seq rover 2 <caps>      hello; restarts the SEQ window
//   M seq <left> <right> <ms> -> OK seq (when the drive ends) tracks at PWM (-400..400) for ms (1..2000)
//   Q seq                    -> S seq F B R L LP RP C      ranges [mm], PWM, collision flag
//   X seq                    -> OK seq                     stop now
//   R seq ...                -> E seq unsupported          (placing the robot: simulators only)
//   bad framing / checksum / over MAX_LINE bytes -> E - badline;  SEQ not 1..65535 -> E - badseq
//
// Sequence numbers: the SEQ of the last executed request is kept with its line and reply. The same
// SEQ and bytes again (a host retry) -> the cached reply, not executed again; the same SEQ with
// other bytes -> "E seq reused"; a SEQ up to 32767 behind the last -> "E seq stale" (a late
// duplicate or a replay), not executed. H is always executed. Motors stop when a drive's time is
// up (poll() must be called often); the drive's reply is sent then. A new request while driving
// ends the drive first (motors off, its reply sent), so X always stops at once.
#ifndef TEACHBOT_ROVER_PROTOCOL_H
#define TEACHBOT_ROVER_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

namespace rover {

const int kProtocolVersion = 2;
const size_t kMaxLine = 96;     // request bytes before "\n" (as MAX_LINE in serial.py)
const size_t kMaxReply = 128;
const long kMaxPwm = 400;
const long kMaxDriveMs = 2000;
const uint16_t kMaxSeq = 65535;
const uint16_t kSeqWindow = 32767;

struct Sensors {
  long range_mm[4];  // front, rear, right, left
  bool collision;
};

// What the protocol needs from the robot: motors, sensors, a millisecond clock.
class Hal {
 public:
  virtual ~Hal() {}
  virtual void drive(int left, int right) = 0;  // PWM -400..400 each; (0, 0) = motors off
  virtual void read(Sensors& s) = 0;
  virtual uint32_t millis() = 0;
};

uint8_t checksum(const char* body, size_t n);
bool seq_newer(uint16_t seq, uint16_t last);

class Protocol {
 public:
  explicit Protocol(Hal& hal, const char* caps = "fw");
  // Feed one received byte. Returns the length of the reply bytes written to `out` (0: none yet;
  // a request that ends a drive gets the drive's reply first, then its own). cap >= 2 * kMaxReply.
  size_t feed(char c, char* out, size_t cap);
  // Ends a drive whose time is up (motors off) and writes its reply. Call every loop.
  size_t poll(char* out, size_t cap);
  uint16_t last_seq() const { return last_seq_; }
  uint32_t executed() const { return executed_; }
  bool driving() const { return driving_; }

 private:
  size_t handle_line(char* out, size_t cap);
  size_t execute(const char* cmd, const char* seq, char** args, int nargs, char* out, size_t cap);
  size_t end_drive(char* out, size_t cap);

  Hal& hal_;
  const char* caps_;
  char line_[kMaxLine];
  size_t len_;
  bool overflow_;
  bool nonblank_;
  char last_line_[kMaxLine + 1];
  size_t last_len_;
  char last_reply_[kMaxReply];
  size_t last_reply_len_;
  uint16_t last_seq_;  // 0: nothing executed since start-up
  int pwm_left_, pwm_right_;
  uint32_t drive_start_, drive_ms_;
  bool driving_;
  char pending_[kMaxReply];  // the reply of the drive under way
  size_t pending_len_;
  uint32_t executed_;
};

}  // namespace rover

#endif  // TEACHBOT_ROVER_PROTOCOL_H
