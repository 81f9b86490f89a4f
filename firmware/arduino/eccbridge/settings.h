// The settings record kept in EEPROM (docs/protocol.md 3.2): defaults, checks, loading with
// migration, and the background writer. Plain C++ (host-tested); the EEPROM itself is the
// sketch's (storage.h): it reads the image at boot and writes the bytes this code hands it.
//
// The record is kept as its wire layout (PackedSetSettings, generated from the protocol's table):
// the same 54 bytes in RAM, in SET_SETTINGS and SETTINGS, and in EEPROM, so no field is encoded
// or decoded on the way. EEPROM image, from address 0 (Grbl's settings.c pattern):
//   0            settings version (SETTINGS_VERSION)
//   1 .. n       the record of that version (n = its size; fields are only ever appended)
//   n+1, n+2     CRC-16/CCITT-FALSE of bytes 0 .. n, little-endian
// An erased EEPROM reads 0xFF: version 0xFF is BLANK. A record of an earlier version is read
// field by field (its fields are a prefix of this version's), the rest at their defaults.
#ifndef ECCB_SETTINGS_H
#define ECCB_SETTINGS_H

#include <stdint.h>

#include "protocol.h"

typedef PackedSetSettings SettingsRecord;

// The drivers take each pair of polarities as an array: &r.enc0_reverse, &r.motor0_reverse.
static_assert(OFF_SET_SETTINGS_ENC1_REVERSE == OFF_SET_SETTINGS_ENC0_REVERSE + 1 &&
                  OFF_SET_SETTINGS_MOTOR1_REVERSE == OFF_SET_SETTINGS_MOTOR0_REVERSE + 1,
              "the polarities of both wheels must be adjacent");

static const uint8_t SETTINGS_IMAGE_SIZE = 1 + PL_SET_SETTINGS + 2;  // version, record, CRC
static const uint8_t SETTINGS_ERASED = 0xFF;  // the version byte of an erased EEPROM

// The record's size in the layout of each settings version: SETTINGS_SIZES[v - 1] for v = 1..
// SETTINGS_VERSION (a later version appends its fields and a size here; the last one is the
// whole SET_SETTINGS payload).
constexpr uint8_t SETTINGS_SIZES[SETTINGS_VERSION] = {PL_SET_SETTINGS};

// The firmware's defaults (config options ECCB_ENCODER_CPR, ECCB_*_REVERSE, ECCB_PID_*,
// ECCB_WATCHDOG_MS, ECCB_TELEMETRY_HZ; no name).
void settings_defaults(SettingsRecord* r);

// The record in force after boot from the EEPROM `image` (SETTINGS_IMAGE_SIZE bytes read from
// address 0) and where it came from (ProtoSettingsStatus). `sizes` lists the record's size per
// version, 1 .. n_versions (the firmware passes SETTINGS_SIZES; the tests an older layout's).
uint8_t settings_load(const uint8_t* image, const uint8_t* sizes, uint8_t n_versions,
                      SettingsRecord* r);

// The index of the first field out of its range (docs/protocol.md 3.2), or -1 if all are in.
int8_t settings_check(const SettingsRecord& r);

// Hands the EEPROM image of a record out byte by byte: start() after a change, then the sketch
// asks for the next byte whenever the EEPROM is ready. Only bytes that differ from the EEPROM's
// are written by the sketch (avr-libc's eeprom_update_byte), about 3.4 ms each.
struct SettingsWriter {
    uint8_t pos;   // next image byte; SETTINGS_IMAGE_SIZE: all handed out; 0xFF: idle
    uint16_t crc;  // of the version byte and the record being written

    void init() { pos = 0xFF; }
    void start(const SettingsRecord& r);
    bool busy() const { return pos != 0xFF; }
    // With the EEPROM ready: true and the next byte (address, value) to write, or false once the
    // last byte's write is over (then idle: the caller reports SETTINGS_SAVED).
    bool next(const SettingsRecord& r, uint8_t* addr, uint8_t* value);
};

#endif  // ECCB_SETTINGS_H
