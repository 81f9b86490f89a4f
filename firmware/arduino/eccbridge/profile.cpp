// Profile tables and executor (see profile.h). Plain C++.
#include "profile.h"

#include "control.h"

uint8_t profile_check_begin(uint8_t kind, uint8_t n_points, uint8_t options, float duration_s,
                            int32_t* detail) {
    *detail = 0;
    if (kind > PK_DUTY_ANGLE) {
        return E_BAD_KIND;
    }
    if (n_points == 0 || n_points > ECCB_MAX_PROFILE_POINTS) {
        return E_PROFILE_TOO_LONG;
    }
    if ((options & (uint8_t)~(PO_REPEAT | PO_HOLD)) != 0) {
        *detail = 3;
        return E_OUT_OF_RANGE;
    }
    const bool angle = kind == PK_SPEED_ANGLE || kind == PK_DUTY_ANGLE;
    const bool needs_duration = angle || (options & PO_REPEAT) != 0;
    if (!eccb_finite(duration_s) || duration_s < 0.0f || (needs_duration && duration_s <= 0.0f)) {
        *detail = 4;
        return E_OUT_OF_RANGE;
    }
    return 0;
}

void profile_begin(ProfileTable* t, uint8_t kind, uint8_t n_points, uint8_t options,
                   float duration_s) {
    t->kind = kind;
    t->options = options;
    t->n_points = n_points;
    t->received = 0;
    t->duration_s = duration_s;
}

uint8_t profile_add(ProfileTable* t, uint8_t first_index, uint8_t count, const ProtoPoint* pts,
                    int32_t* detail) {
    *detail = 0;
    if (t->n_points == 0) {
        *detail = first_index;
        return E_PROFILE_ORDER;
    }
    if (count == 0 || count > PROFILE_DATA_POINTS) {
        *detail = 2;
        return E_OUT_OF_RANGE;
    }
    if (first_index != t->received) {
        *detail = first_index;
        return E_PROFILE_ORDER;
    }
    if ((uint16_t)first_index + count > t->n_points) {
        *detail = 2;
        return E_OUT_OF_RANGE;
    }
    const bool angle = t->is_angle();
    const float ymax = t->is_speed() ? ECCB_MAX_SPEED_RAD_S : 1.0f;
    // The points go into their slots first and are checked there (against the slot before);
    // `received` only advances when all are valid, so a refused chunk leaves no trace.
    for (uint8_t i = 0; i < count; ++i) {
        const uint8_t j = (uint8_t)(first_index + i);
        const float x = pts[i].x;
        const float y = pts[i].y;
        t->x[j] = x;
        t->y[j] = y;
        bool x_ok = eccb_finite(x) && (j == 0 ? (angle ? x >= 0.0f : x == 0.0f) : x > t->x[j - 1]);
        if (angle && !(x < ECCB_TWO_PI)) {
            x_ok = false;
        }
        if (!x_ok) {
            *detail = j;
            return E_PROFILE_ORDER;
        }
        if (!eccb_finite(y) || y > ymax || y < -ymax) {
            *detail = 4 + 2 * i + 1;
            return E_OUT_OF_RANGE;
        }
    }
    t->received = (uint8_t)(t->received + count);
    return 0;
}

uint32_t profile_ticks_ceil(float seconds) {
    const float v = seconds * ECCB_RATE_HZ - 0.001f;
    if (!(v > 0.0f)) {
        return 0;
    }
    if (v >= 4294967040.0f) {
        return 0xFFFFFFFFUL;
    }
    uint32_t u = (uint32_t)v;
    if ((float)u < v) {
        ++u;
    }
    return u;
}

void profile_start(ProfileRun* r, const ProfileTable& t) {
    const uint8_t n = t.n_points;
    const float last_x = t.x[n - 1];
    r->running = true;
    r->k = 0;
    r->k0 = 0;
    r->offset = 0.0f;
    r->seg = 0;
    r->slope_seg = 0xFF;
    r->slope = 0.0f;
    r->span = last_x;
    if (t.is_angle()) {
        r->end_tick = profile_ticks_ceil(t.duration_s);
    } else if (t.options & PO_REPEAT) {
        r->end_tick = profile_ticks_ceil(t.duration_s);
    } else {
        if (t.duration_s > 0.0f && t.duration_s < last_x) {
            r->span = t.duration_s;
        }
        r->end_tick = profile_ticks_ceil(r->span);
    }
}

namespace {

// The value at u: time within the table (time kinds, clamped to the first and last point) or
// the wheel angle in [0, 2*pi) (angle kinds, periodic: the last segment runs from the last point
// to the first + 2*pi). Linear interpolation in the segment containing u, found from the cached
// one (u moves by a fraction of a segment per tick) or by a scan when it changed. The segment's
// slope is cached: the one division happens once per segment change.
float eval(ProfileRun* r, const ProfileTable& t, float u, bool wrap) {
    const uint8_t n = t.n_points;
    const uint8_t last = (uint8_t)(n - 1);
    if (n == 1 || (!wrap && u <= t.x[0])) {
        return t.y[0];
    }
    if (!wrap && u >= t.x[last]) {
        return t.y[last];
    }
    uint8_t s = r->seg;
    const bool inside = s < last ? (u >= t.x[s] && u < t.x[s + 1])
                                 : (s == last && (u >= t.x[last] || u < t.x[0]));
    if (!inside) {
        if (u < t.x[0]) {
            s = last;  // only with wrap: below the first point is the wrap segment
        } else {
            s = 0;
            while (s < last && u >= t.x[s + 1]) {
                ++s;
            }
        }
        r->seg = s;
    }
    if (r->slope_seg != s) {
        const uint8_t s1 = s < last ? (uint8_t)(s + 1) : 0;
        float dx = t.x[s1] - t.x[s];
        if (s == last) {
            dx += ECCB_TWO_PI;
        }
        r->slope = (t.y[s1] - t.y[s]) / dx;  // dx > 0: x strictly increasing, within 2*pi
        r->slope_seg = s;
    }
    float d = u - t.x[s];
    if (d < 0.0f) {
        d += ECCB_TWO_PI;  // wrap segment, u below the first point
    }
    return t.y[s] + d * r->slope;
}

}  // namespace

bool profile_step(ProfileRun* r, const ProfileTable& t, float angle_rad, float* value) {
    const bool ending = r->k >= r->end_tick;
    float v;
    if (t.is_angle()) {
        v = eval(r, t, angle_rad, true);
    } else if ((t.options & PO_REPEAT) && r->span > 0.0f) {
        const float period = r->span;
        float tt = r->offset + (float)(r->k - r->k0) * ECCB_DT;
        if (tt >= period) {
            tt -= period;
            if (tt >= period) {  // a period shorter than a tick
                tt -= period * (float)(uint32_t)(tt / period);
            }
            if (!(tt >= 0.0f && tt < period)) {
                tt = 0.0f;
            }
            r->offset = tt;
            r->k0 = r->k;
        }
        v = eval(r, t, tt, false);
    } else {  // not repeating, or a repeating single point (period 0): a constant y[0]
        float tt = (float)r->k * ECCB_DT;
        if (ending || tt > r->span) {
            tt = r->span;
        }
        v = eval(r, t, tt, false);
    }
    *value = v;
    if (ending) {
        r->running = false;
        return false;
    }
    if (r->k != 0xFFFFFFFFUL) {
        ++r->k;
    }
    return true;
}
