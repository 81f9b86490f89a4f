// The two DC motors through a dual H-bridge (pins and driver wiring in cpu_map.h). AVR only.
//
// Motors are off (coast: PWM low, IN1 = IN2 = low) from boot until commanded. motors_apply()
// writes the control tick's duties straight to the timer and port registers (no analogWrite:
// a few cycles instead of several microseconds). The emergency stop cuts the outputs from the
// receive interrupt with motors_kill_from_isr(), and motors_apply() checks the latch with
// interrupts masked, so a tick that computed its duties before the ESTOP arrived cannot switch
// the motors back on.
#ifndef ECCB_MOTORS_H
#define ECCB_MOTORS_H

#include "safety.h"

void motors_init();
// Duties in [-1, 1] (positive = phi increasing); PWM = round(|duty| * 255), 8 bits. reverse[i]
// 1 drives motor i the other way (the settings' motor0_reverse, motor1_reverse).
void motors_apply(float duty0, float duty1, const EstopLatch& estop, const uint8_t reverse[2]);
// Everything off and STBY low, now. Safe in an interrupt (and with interrupts enabled).
void motors_kill_from_isr();

#endif  // ECCB_MOTORS_H
