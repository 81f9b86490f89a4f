// A simulated wheel for the host tests: the paper's DC motor (eq. 4, M = M0 - k|w| at full
// voltage; with PWM duty u the torque is u*M0 - k*w) driving the eccentric's inertia
// J = m1 a^2 = 0.5 kg * (0.06 m)^2, integrated finely between control ticks, read through an
// ideal quadrature encoder of ECCB_ENCODER_CPR counts per turn (floor of the angle in counts).
// First order, time constant J/k = 90 ms, free speed M0/k = 17.05 rad/s at full duty.
#ifndef ECCB_TEST_RIG_MODEL_H
#define ECCB_TEST_RIG_MODEL_H

#include <math.h>
#include <stdint.h>

#include "config.h"

struct WheelModel {
    double J = 0.5 * 0.06 * 0.06;
    double M0 = 0.341;
    double k = 0.02;
    double load = 0.0;  // extra torque against the motion, N m
    double phi = 0.0;   // rad
    double w = 0.0;     // rad/s

    void step(double duty, double dt, int substeps = 50) {
        const double h = dt / substeps;
        for (int i = 0; i < substeps; ++i) {
            const double dw = (M0 * duty - k * w - load) / J;
            w += dw * h;
            phi += w * h;
        }
    }
    int32_t counts() const {
        return (int32_t)floor(phi * (double)ECCB_ENCODER_CPR / (2.0 * M_PI));
    }
};

#endif  // ECCB_TEST_RIG_MODEL_H
