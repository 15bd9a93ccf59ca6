// Rover serial line protocol v2, robot side (see protocol.h). Mirrors
// teachbot/robots/rover/fake.py byte for byte (tested by tests/hardware/test_rover_firmware.py).
#include "protocol.h"

#include <string.h>

namespace rover {

namespace {

// Python's str.split() whitespace for ASCII: \t \n \v \f \r, 0x1c-0x1f, space.
bool is_space(char c) {
  unsigned char u = static_cast<unsigned char>(c);
  return u == ' ' || (u >= 0x09 && u <= 0x0d) || (u >= 0x1c && u <= 0x1f);
}

// Python's bytes.strip() whitespace: \t \n \v \f \r, space (not 0x1c-0x1f).
bool is_byte_space(char c) {
  unsigned char u = static_cast<unsigned char>(c);
  return u == ' ' || (u >= 0x09 && u <= 0x0d);
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

// A strict integer: optional sign, 1-6 digits (as fake.py's _int).
bool parse_int(const char* s, long* v) {
  const char* p = s;
  bool neg = false;
  if (*p == '+' || *p == '-') neg = (*p++ == '-');
  size_t n = 0;
  long x = 0;
  for (; *p; ++p, ++n) {
    if (*p < '0' || *p > '9' || n >= 6) return false;
    x = 10 * x + (*p - '0');
  }
  if (n == 0) return false;
  *v = neg ? -x : x;
  return true;
}

// SEQ: 1-5 digits, value 1..65535 (leading zeros allowed, as Python's int()).
bool parse_seq(const char* s, uint16_t* seq) {
  size_t n = strlen(s);
  if (n == 0 || n > 5) return false;
  long x = 0;
  for (size_t i = 0; i < n; ++i) {
    if (s[i] < '0' || s[i] > '9') return false;
    x = 10 * x + (s[i] - '0');
  }
  if (x < 1 || x > kMaxSeq) return false;
  *seq = static_cast<uint16_t>(x);
  return true;
}

// Builds "body*CK\n" in a fixed buffer.
class Line {
 public:
  Line(char* buf, size_t cap) : buf_(buf), cap_(cap), n_(0) {}
  Line& word(const char* s) {
    if (n_) put(' ');
    while (*s) put(*s++);
    return *this;
  }
  Line& num(long v) {
    char tmp[12];
    int i = 0;
    bool neg = v < 0;
    unsigned long u = neg ? -static_cast<unsigned long>(v) : static_cast<unsigned long>(v);
    do {
      tmp[i++] = static_cast<char>('0' + u % 10);
      u /= 10;
    } while (u);
    if (n_) put(' ');
    if (neg) put('-');
    while (i) put(tmp[--i]);
    return *this;
  }
  size_t finish() {
    uint8_t ck = checksum(buf_, n_);
    static const char hex[] = "0123456789ABCDEF";
    put('*');
    put(hex[ck >> 4]);
    put(hex[ck & 15]);
    put('\n');
    return n_;
  }

 private:
  void put(char c) {
    if (n_ < cap_) buf_[n_++] = c;
  }
  char* buf_;
  size_t cap_, n_;
};

}  // namespace

uint8_t checksum(const char* body, size_t n) {
  uint8_t ck = 0;
  for (size_t i = 0; i < n; ++i) ck ^= static_cast<uint8_t>(body[i]);
  return ck;
}

bool seq_newer(uint16_t seq, uint16_t last) {
  long d = (static_cast<long>(seq) - static_cast<long>(last)) % kMaxSeq;
  if (d < 0) d += kMaxSeq;
  return d >= 1 && d <= kSeqWindow;
}

Protocol::Protocol(Hal& hal, const char* caps)
    : hal_(hal),
      caps_(caps),
      len_(0),
      overflow_(false),
      nonblank_(false),
      last_len_(0),
      last_reply_len_(0),
      last_seq_(0),
      pwm_left_(0),
      pwm_right_(0),
      drive_start_(0),
      drive_ms_(0),
      driving_(false),
      pending_len_(0),
      executed_(0) {
  hal_.drive(0, 0);  // motors off at start-up
}

size_t Protocol::end_drive(char* out, size_t cap) {
  if (!driving_) return 0;
  driving_ = false;
  pwm_left_ = pwm_right_ = 0;
  hal_.drive(0, 0);
  size_t n = pending_len_ < cap ? pending_len_ : cap;
  memcpy(out, pending_, n);
  pending_len_ = 0;
  return n;
}

size_t Protocol::poll(char* out, size_t cap) {
  if (driving_ && static_cast<uint32_t>(hal_.millis() - drive_start_) >= drive_ms_) return end_drive(out, cap);
  return 0;
}

size_t Protocol::feed(char c, char* out, size_t cap) {
  if (c != '\n') {
    nonblank_ = nonblank_ || !is_byte_space(c);
    if (len_ < kMaxLine) {
      line_[len_++] = c;
    } else {
      overflow_ = true;  // keep reading to the newline; the line is bad
    }
    return 0;
  }
  size_t n = nonblank_ ? handle_line(out, cap) : 0;  // an empty line gets no reply
  len_ = 0;
  overflow_ = nonblank_ = false;
  return n;
}

size_t Protocol::handle_line(char* out, size_t cap) {
  // A request arriving while a drive runs ends the drive (its reply goes first).
  size_t pre = end_drive(out, cap);
  out += pre;
  cap -= pre;
  // strip("\r\n") on both ends, then framing: body "*" CK
  size_t a = 0, b = len_;
  while (a < b && (line_[a] == '\r' || line_[a] == '\n')) ++a;
  while (b > a && (line_[b - 1] == '\r' || line_[b - 1] == '\n')) --b;
  bool ok = !overflow_ && b - a >= 3 && line_[b - 3] == '*';
  for (size_t i = 0; ok && i < len_; ++i) ok = static_cast<unsigned char>(line_[i]) < 0x80;
  if (ok) {
    // exactly one '*': the one before CK
    for (size_t i = a; i < b; ++i) ok = ok && (line_[i] != '*' || i == b - 3);
    int h1 = hex_value(line_[b - 2]), h2 = hex_value(line_[b - 1]);
    ok = ok && h1 >= 0 && h2 >= 0 && checksum(line_ + a, b - a - 3) == ((h1 << 4) | h2);
  }
  char body[kMaxLine + 1];
  char* fields[kMaxLine / 2 + 2];
  int nf = 0;
  if (ok) {
    size_t n = b - a - 3;
    memcpy(body, line_ + a, n);
    body[n] = 0;
    for (size_t i = 0; i < n;) {
      while (i < n && is_space(body[i])) body[i++] = 0;
      if (i < n) fields[nf++] = body + i;
      while (i < n && !is_space(body[i])) ++i;
    }
    ok = nf >= 2;
  }
  if (!ok) return pre + Line(out, cap).word("E").word("-").word("badline").finish();
  uint16_t seq;
  if (!parse_seq(fields[1], &seq)) return pre + Line(out, cap).word("E").word("-").word("badseq").finish();
  size_t key = len_;  // the cached line: the raw bytes without trailing '\r' (as fake.py)
  while (key > 0 && line_[key - 1] == '\r') --key;
  bool hello = strcmp(fields[0], "H") == 0;
  if (!hello && last_seq_ && seq == last_seq_) {
    if (key == last_len_ && memcmp(line_, last_line_, key) == 0) {
      size_t n = last_reply_len_ < cap ? last_reply_len_ : cap;
      memcpy(out, last_reply_, n);  // a retry: answer again, do not act again
      return pre + n;
    }
    return pre + Line(out, cap).word("E").word(fields[1]).word("reused").finish();
  }
  if (!hello && last_seq_ && !seq_newer(seq, last_seq_))
    return pre + Line(out, cap).word("E").word(fields[1]).word("stale").finish();
  char reply[kMaxReply];
  size_t n = execute(fields[0], fields[1], fields + 2, nf - 2, reply, sizeof reply);
  ++executed_;
  last_seq_ = seq;
  memcpy(last_line_, line_, key);
  last_len_ = key;
  memcpy(last_reply_, reply, n);
  last_reply_len_ = n;
  if (driving_) {  // M: the reply waits for the end of the drive
    memcpy(pending_, reply, n);
    pending_len_ = n;
    return pre;
  }
  if (n > cap) n = cap;
  memcpy(out, reply, n);
  return pre + n;
}

size_t Protocol::execute(const char* cmd, const char* seq, char** args, int nargs, char* out, size_t cap) {
  Line r(out, cap);
  if (strcmp(cmd, "H") == 0) {
    if (nargs != 0) return r.word("E").word(seq).word("badargs").finish();
    return r.word("OK").word(seq).word("rover").num(kProtocolVersion).word(caps_).finish();
  }
  if (strcmp(cmd, "M") == 0) {
    long left, right, ms;
    if (nargs != 3 || !parse_int(args[0], &left) || !parse_int(args[1], &right) || !parse_int(args[2], &ms))
      return r.word("E").word(seq).word("badargs").finish();
    if (left < -kMaxPwm || left > kMaxPwm || right < -kMaxPwm || right > kMaxPwm || ms <= 0 || ms > kMaxDriveMs)
      return r.word("E").word(seq).word("out-of-range").finish();
    pwm_left_ = static_cast<int>(left);
    pwm_right_ = static_cast<int>(right);
    hal_.drive(pwm_left_, pwm_right_);
    drive_start_ = hal_.millis();
    drive_ms_ = static_cast<uint32_t>(ms);
    driving_ = true;
    return r.word("OK").word(seq).finish();
  }
  if (strcmp(cmd, "Q") == 0) {
    if (nargs != 0) return r.word("E").word(seq).word("badargs").finish();
    Sensors s;
    hal_.read(s);
    r.word("S").word(seq);
    for (int i = 0; i < 4; ++i) r.num(s.range_mm[i]);
    return r.num(pwm_left_).num(pwm_right_).num(s.collision ? 1 : 0).finish();
  }
  if (strcmp(cmd, "X") == 0) {
    if (nargs != 0) return r.word("E").word(seq).word("badargs").finish();
    pwm_left_ = pwm_right_ = 0;
    hal_.drive(0, 0);
    return r.word("OK").word(seq).finish();
  }
  if (strcmp(cmd, "R") == 0) return r.word("E").word(seq).word("unsupported").finish();
  return r.word("E").word(seq).word("unknown-command").word(cmd).finish();
}

}  // namespace rover
