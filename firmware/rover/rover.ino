// teachbot rover firmware (seed 004 §3): the serial line protocol v2 of
// teachbot.robots.rover.serial on an Arduino tracked robot. All protocol logic is in
// protocol.{h,cpp} (portable, tested on the PC against the Python driver); this file is only the
// hardware: two motors and four HC-SR04 ultrasonic sensors.
//
// Boards (pick one with the #define below):
//   ZUMO32U4   Pololu Zumo 32U4 (its Zumo32U4 library drives the motors; PWM -400..400 native)
//   (default)  any Arduino + a TB6612FNG / L298N-style driver: per motor one PWM pin and two
//              direction pins; PWM -400..400 is scaled to analogWrite's 0..255
// HC-SR04 x 4 (front, rear, right, left): TRIG and ECHO pins below; 5 V, common ground.
// Serial: USB at 115200 baud, or an HC-05 Bluetooth module on Serial1 (#define USE_SERIAL1).
// Wiring tables and the first-run checklist: docs/real_robots.md.

// #define ZUMO32U4
// #define USE_SERIAL1

#include "protocol.h"

#ifdef ZUMO32U4
#include <Zumo32U4.h>
Zumo32U4Motors motors;
#else
const int PWM_L = 5, IN1_L = 7, IN2_L = 8;    // left motor
const int PWM_R = 6, IN1_R = 9, IN2_R = 10;   // right motor
#endif

#ifdef USE_SERIAL1
#define LINK Serial1
#else
#define LINK Serial
#endif

// front, rear, right, left
const int TRIG[4] = {A0, A2, A4, 11};
const int ECHO[4] = {A1, A3, A5, 12};
const unsigned long ECHO_TIMEOUT_US = 25000UL;  // ~4.3 m; no echo -> reported as 4000 mm

class ArduinoHal : public rover::Hal {
 public:
  void drive(int left, int right) override {
#ifdef ZUMO32U4
    motors.setSpeeds(left, right);
#else
    one(PWM_L, IN1_L, IN2_L, left);
    one(PWM_R, IN1_R, IN2_R, right);
#endif
  }
  void read(rover::Sensors& s) override {
    for (int i = 0; i < 4; ++i) {
      digitalWrite(TRIG[i], LOW);
      delayMicroseconds(2);
      digitalWrite(TRIG[i], HIGH);
      delayMicroseconds(10);
      digitalWrite(TRIG[i], LOW);
      unsigned long us = pulseIn(ECHO[i], HIGH, ECHO_TIMEOUT_US);
      s.range_mm[i] = us ? static_cast<long>(us * 343UL / 2000UL) : 4000L;  // 343 m/s, there and back
    }
    s.collision = false;  // no bump sensor in this build
  }
  uint32_t millis() override { return ::millis(); }

 private:
#ifndef ZUMO32U4
  static void one(int pwm, int in1, int in2, int v) {
    digitalWrite(in1, v > 0 ? HIGH : LOW);
    digitalWrite(in2, v < 0 ? HIGH : LOW);
    analogWrite(pwm, static_cast<int>(static_cast<long>(abs(v)) * 255L / rover::kMaxPwm));
  }
#endif
};

ArduinoHal hal;
rover::Protocol* proto = nullptr;
char out[2 * rover::kMaxReply];

void setup() {
#ifndef ZUMO32U4
  const int pins[] = {PWM_L, IN1_L, IN2_L, PWM_R, IN1_R, IN2_R};
  for (int p : pins) {
    pinMode(p, OUTPUT);
    digitalWrite(p, LOW);  // motors off before anything else
  }
#endif
  for (int i = 0; i < 4; ++i) {
    pinMode(TRIG[i], OUTPUT);
    pinMode(ECHO[i], INPUT);
  }
  static rover::Protocol p(hal, "fw");
  proto = &p;
  LINK.begin(115200);
}

void loop() {
  size_t n = proto->poll(out, sizeof out);  // a drive whose time is up: motors off, reply sent
  if (n) LINK.write(reinterpret_cast<const uint8_t*>(out), n);
  while (LINK.available()) {
    n = proto->feed(static_cast<char>(LINK.read()), out, sizeof out);
    if (n) LINK.write(reinterpret_cast<const uint8_t*>(out), n);
  }
}
