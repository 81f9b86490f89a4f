// The settings record (see settings.h). Plain C++.
#include "settings.h"

#include <string.h>

#include "config.h"
#include "control.h"

static_assert(OFF_SET_SETTINGS_MOTOR1_REVERSE == OFF_SET_SETTINGS_ENC0_REVERSE + 3 &&
                  OFF_SET_SETTINGS_KFF1 == OFF_SET_SETTINGS_KP0 + 28,
              "the polarities and the gains are read in loops: adjacent, in this order");
static_assert(SETTINGS_SIZES[SETTINGS_VERSION - 1] == PL_SET_SETTINGS,
              "the current version's record is the whole SET_SETTINGS payload");
static_assert(PL_SETTINGS == OFF_SETTINGS_COUNTS_PER_REV + PL_SET_SETTINGS &&
                  OFF_SETTINGS_NAME - OFF_SETTINGS_COUNTS_PER_REV == OFF_SET_SETTINGS_NAME,
              "SETTINGS is cmd_seq followed by the SET_SETTINGS record");

namespace {

uint16_t image_crc(const SettingsRecord& r, uint8_t version, uint8_t size) {
    return crc16_ccitt_continue(crc16_ccitt_update(0xFFFF, version), (const uint8_t*)&r, size);
}

}  // namespace

void settings_defaults(SettingsRecord* r) {
    memset((void*)r, 0, sizeof *r);  // name empty
    r->counts_per_rev = ECCB_ENCODER_CPR;
    r->enc0_reverse = ECCB_ENC0_REVERSE;
    r->enc1_reverse = ECCB_ENC1_REVERSE;
    r->motor0_reverse = ECCB_MOTOR0_REVERSE;
    r->motor1_reverse = ECCB_MOTOR1_REVERSE;
    r->watchdog_ms = ECCB_WATCHDOG_MS;
    r->telemetry_hz = ECCB_TELEMETRY_HZ;
    r->kp0 = r->kp1 = ECCB_PID_KP;
    r->ki0 = r->ki1 = ECCB_PID_KI;
    r->kd0 = r->kd1 = ECCB_PID_KD;
    r->kff0 = r->kff1 = ECCB_PID_KFF;
}

uint8_t settings_load(const uint8_t* image, const uint8_t* sizes, uint8_t n_versions,
                      SettingsRecord* r) {
    settings_defaults(r);
    const uint8_t version = image[0];
    if (version == SETTINGS_ERASED) {
        return SETTINGS_BLANK;
    }
    if (version == 0 || version > n_versions) {
        return SETTINGS_CORRUPT;
    }
    const uint8_t size = sizes[version - 1];
    SettingsRecord stored;
    memcpy(&stored, image + 1, size);
    if (image_crc(stored, version, size) != proto_get_u16(image + 1 + size)) {
        return SETTINGS_CORRUPT;
    }
    SettingsRecord checked = *r;  // the fields an older version lacks keep their defaults
    memcpy(&checked, &stored, size);
    if (settings_check(checked) >= 0) {
        return SETTINGS_CORRUPT;  // a good checksum over values this firmware refuses
    }
    *r = checked;
    return version == n_versions ? SETTINGS_STORED : SETTINGS_MIGRATED;
}

int8_t settings_check(const SettingsRecord& r) {
    if (r.counts_per_rev < COUNTS_PER_REV_MIN) {
        return 0;
    }
    const uint8_t* p = (const uint8_t*)&r;
    for (uint8_t i = 0; i < 4; ++i) {  // the four polarities, adjacent (settings.h)
        if (p[OFF_SET_SETTINGS_ENC0_REVERSE + i] > 1) {
            return (int8_t)(1 + i);
        }
    }
    if (r.watchdog_ms < WATCHDOG_MIN_MS || r.watchdog_ms > WATCHDOG_MAX_MS) {
        return 5;
    }
    if (r.telemetry_hz > ECCB_CONTROL_RATE_HZ) {
        return 6;
    }
    const int8_t g = eccb_gains_check(p + OFF_SET_SETTINGS_KP0, 8);
    if (g >= 0) {
        return (int8_t)(7 + g);
    }
    // name: printable ASCII, then zero bytes only
    bool ended = false;
    for (uint8_t i = 0; i < N_SET_SETTINGS_NAME; ++i) {
        const uint8_t c = r.name[i];
        if (c == 0) {
            ended = true;
        } else if (ended || c < 0x20 || c > 0x7E) {
            return 15;
        }
    }
    return -1;
}

void SettingsWriter::start(const SettingsRecord& r) {
    crc = image_crc(r, SETTINGS_VERSION, PL_SET_SETTINGS);
    pos = 0;
}

bool SettingsWriter::next(const SettingsRecord& r, uint8_t* addr, uint8_t* value) {
    if (pos >= SETTINGS_IMAGE_SIZE) {
        pos = 0xFF;  // the EEPROM is ready again: the last byte is written
        return false;
    }
    uint8_t v;
    if (pos == 0) {
        v = SETTINGS_VERSION;
    } else if (pos <= PL_SET_SETTINGS) {
        v = ((const uint8_t*)&r)[pos - 1];
    } else {
        v = (uint8_t)(pos == PL_SET_SETTINGS + 1 ? crc : crc >> 8);
    }
    *addr = pos;
    *value = v;
    ++pos;
    return true;
}
