// H-bridge outputs (see motors.h). AVR only.
//
// The outputs are written straight to the port and timer registers named in cpu_map.h: a few
// cycles each, so every tick rewrites them and the interrupt-time cut is immediate.
#include "motors.h"

#include <Arduino.h>
#include <util/atomic.h>

#include "config.h"
#include "control.h"
#include "cpu_map.h"

namespace {

// Direction each bridge drives now (-1, 0, +1): a change of direction passes through PWM 0.
int8_t g_dir[2];

inline void pwm0(uint8_t v) {
    if (v == 0) {
        PWM0_TCCR &= (uint8_t)~PWM0_COM;
        ECCB_OUT_LOW(PWM0_PORT, PWM0_BIT);
    } else {
        PWM0_OCR = v;
        PWM0_TCCR |= PWM0_COM;
    }
}

inline void pwm1(uint8_t v) {
    if (v == 0) {
        PWM1_TCCR &= (uint8_t)~PWM1_COM;
        ECCB_OUT_LOW(PWM1_PORT, PWM1_BIT);
    } else {
        PWM1_OCR = v;
        PWM1_TCCR |= PWM1_COM;
    }
}

inline void dir0(int8_t d) {
    ECCB_OUT_SET(M0_IN1_PORT, M0_IN1_BIT, d > 0);
    ECCB_OUT_SET(M0_IN2_PORT, M0_IN2_BIT, d < 0);
}

inline void dir1(int8_t d) {
    ECCB_OUT_SET(M1_IN1_PORT, M1_IN1_BIT, d > 0);
    ECCB_OUT_SET(M1_IN2_PORT, M1_IN2_BIT, d < 0);
}

void all_off() {
    pwm0(0);
    pwm1(0);
    dir0(0);
    dir1(0);
    g_dir[0] = g_dir[1] = 0;
}

// |duty| to 8-bit PWM (rounded) and the direction, with the wheel's reverse option applied.
uint8_t to_pwm(float duty, bool reverse, int8_t* dir) {
    const uint8_t pwm = eccb_pwm8(duty);
    *dir = pwm == 0 ? 0 : ((eccb_lt0(duty) != reverse) ? -1 : 1);
    return pwm;
}

}  // namespace

void motors_init() {
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        all_off();
        // D5, D6, D8-D12 to outputs (the port bits are low already: no glitch), written to the
        // direction registers as pinMode(pin, OUTPUT) does, without the core's pin tables.
#if defined(ECCB_CPU_UNO)
        PWM_DDR |= (uint8_t)PWM_DDR_BITS;
        BRIDGE_DDR |= (uint8_t)BRIDGE_DDR_BITS;
#elif defined(ECCB_CPU_MEGA)
        PWM0_DDR |= (uint8_t)PWM0_BIT;
        PWM1_DDR |= (uint8_t)PWM1_BIT;
        M0_DDR |= (uint8_t)(M0_IN1_BIT | M0_IN2_BIT);
        M1_DDR |= (uint8_t)(M1_IN1_BIT | M1_IN2_BIT | STBY_BIT);
#endif
    }
    ECCB_OUT_HIGH(STBY_PORT, STBY_BIT);  // driver enabled; the outputs stay off until commanded
}

void motors_apply(float duty0, float duty1, const EstopLatch& estop, const uint8_t reverse[2]) {
    int8_t d0;
    int8_t d1;
    const uint8_t p0 = to_pwm(duty0, reverse[0] != 0, &d0);
    const uint8_t p1 = to_pwm(duty1, reverse[1] != 0, &d1);
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
        if (estop.is_latched()) {
            all_off();
            ECCB_OUT_LOW(STBY_PORT, STBY_BIT);
        } else {
            ECCB_OUT_HIGH(STBY_PORT, STBY_BIT);
            // Off first when the direction changes, so the old direction never sees the new duty.
            if (d0 != g_dir[0]) {
                pwm0(0);
                dir0(d0);
                g_dir[0] = d0;
            }
            if (d1 != g_dir[1]) {
                pwm1(0);
                dir1(d1);
                g_dir[1] = d1;
            }
            pwm0(p0);
            pwm1(p1);
        }
    }
}

void motors_kill_from_isr() {
    all_off();
    ECCB_OUT_LOW(STBY_PORT, STBY_BIT);
}
