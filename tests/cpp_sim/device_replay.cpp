// Replays a virtual-device trace through the firmware's own logic and prints what it sends.
//
// tests/test_sim_device_firmware.py records a session of the Python virtual device (every call
// into its port of the firmware logic, with its inputs and the transmit-ring space it saw), feeds
// it here line by line, and compares this program's output with what the port wrote: the same
// bytes and the same duties, bit for bit. Built with the host's g++ from the sketch's plain-C++
// files (control, profile, motion, report, device, commands, protocol), like firmware/tests.
//
// Input, one call per line (integers in decimal, bytes in hex, "-" for none):
//   B raw0 raw1 cause hex      | n s1..sn    device_init (hex: the EEPROM's settings image) +
//                                            device_boot_event + flush_events
//   R t raw0 raw1 hex          | n s1..sn    bytes to the decoder; per frame commands_handle,
//                                            device_service_estop, flush_events
//   E                          | 0           the receive interrupt's ESTOP (trigger_isr)
//   T t raw0 raw1 rxe rxo      | n s1..sn    device_tick
//   S t ready                  | n s1..sn    device_service_estop, the EEPROM step (if `ready`
//                                            and a write is pending: device_settings_write),
//                                            flush_events
// where s1..sn are the values serial_tx_space() returns during that call, in order.
// Output, one line per call: "<op> <hex or -> [duty0 bits, duty1 bits for T] [EEPROM address
// and value written, -1 -1 for none, for S] [SPACE!]", the last marker if the call read the
// space a different number of times than the port did.
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <string>
#include <vector>

#include "commands.h"
#include "device.h"
#include "protocol.h"

static std::vector<uint8_t> g_out;
static std::vector<long> g_space;
static size_t g_space_next = 0;
static bool g_space_mismatch = false;

uint16_t serial_tx_space() {
    if (g_space_next < g_space.size()) {
        return (uint16_t)g_space[g_space_next++];
    }
    g_space_mismatch = true;
    return 0;
}

void serial_write(const uint8_t* data, uint8_t n) { g_out.insert(g_out.end(), data, data + n); }

static Device g_dev;
static ProtoDecoder g_dec;

static std::vector<std::string> split(const std::string& line) {
    std::vector<std::string> out;
    size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && (line[i] == ' ' || line[i] == '\n' || line[i] == '\r')) {
            ++i;
        }
        size_t j = i;
        while (j < line.size() && line[j] != ' ' && line[j] != '\n' && line[j] != '\r') {
            ++j;
        }
        if (j > i) {
            out.push_back(line.substr(i, j - i));
        }
        i = j;
    }
    return out;
}

static std::vector<uint8_t> unhex(const std::string& s) {
    std::vector<uint8_t> out;
    if (s == "-") {
        return out;
    }
    for (size_t i = 0; i + 1 < s.size(); i += 2) {
        out.push_back((uint8_t)strtoul(s.substr(i, 2).c_str(), NULL, 16));
    }
    return out;
}

static void print_out(const char* op) {
    printf("%s ", op);
    if (g_out.empty()) {
        printf("-");
    }
    for (uint8_t b : g_out) {
        printf("%02x", b);
    }
}

int main() {
    static char buf[1 << 16];
    while (fgets(buf, sizeof buf, stdin) != NULL) {
        std::string line(buf);
        const size_t bar = line.find('|');
        if (bar == std::string::npos) {
            fprintf(stderr, "bad line: %s", buf);
            return 2;
        }
        std::vector<std::string> a = split(line.substr(0, bar));
        std::vector<std::string> sp = split(line.substr(bar + 1));
        g_space.clear();
        for (size_t i = 1; i < sp.size(); ++i) {
            g_space.push_back(strtol(sp[i].c_str(), NULL, 10));
        }
        g_space_next = 0;
        g_space_mismatch = false;
        g_out.clear();
        const std::string op = a.at(0);
        uint32_t duty_bits[2] = {0, 0};
        int written[2] = {-1, -1};
        if (op == "B") {
            const int32_t raw[2] = {(int32_t)strtol(a.at(1).c_str(), NULL, 10),
                                    (int32_t)strtol(a.at(2).c_str(), NULL, 10)};
            const std::vector<uint8_t> eeprom = unhex(a.at(4));
            if (eeprom.size() != SETTINGS_IMAGE_SIZE) {
                fprintf(stderr, "B: an EEPROM image of %u bytes\n", (unsigned)eeprom.size());
                return 2;
            }
            device_init(&g_dev, 0, raw, (uint16_t)strtoul(a.at(3).c_str(), NULL, 10),
                        eeprom.data());
            g_dec.reset();
            device_boot_event(&g_dev, 0);
            g_dev.out.flush_events();
        } else if (op == "R") {
            const uint32_t t = (uint32_t)strtoul(a.at(1).c_str(), NULL, 10);
            const int32_t raw[2] = {(int32_t)strtol(a.at(2).c_str(), NULL, 10),
                                    (int32_t)strtol(a.at(3).c_str(), NULL, 10)};
            const std::vector<uint8_t> bytes = unhex(a.at(4));
            const uint32_t unknown_before = g_dec.unknown_type;
            std::vector<ProtoFrame> frames;
            for (uint8_t b : bytes) {
                ProtoFrame f;
                if (g_dec.push(b, &f)) {
                    frames.push_back(f);
                }
            }
            if (g_dec.unknown_type != unknown_before) {
                g_dev.host_wd.feed(t);  // as the sketch's loop: a CRC-correct frame of any type
            }
            for (const ProtoFrame& f : frames) {
                commands_handle(&g_dev, f, t, raw);
                device_service_estop(&g_dev, t);
                g_dev.out.flush_events();
            }
        } else if (op == "E") {
            g_dev.estop.trigger_isr();
        } else if (op == "T") {
            const uint32_t t = (uint32_t)strtoul(a.at(1).c_str(), NULL, 10);
            const int32_t raw[2] = {(int32_t)strtol(a.at(2).c_str(), NULL, 10),
                                    (int32_t)strtol(a.at(3).c_str(), NULL, 10)};
            LinkStats link;
            link.rx_errors = (uint16_t)strtoul(a.at(4).c_str(), NULL, 10);
            link.rx_overflows = (uint16_t)strtoul(a.at(5).c_str(), NULL, 10);
            device_tick(&g_dev, t, raw, link);
            duty_bits[0] = eccb_bits(g_dev.motion.w[0].duty_out);
            duty_bits[1] = eccb_bits(g_dev.motion.w[1].duty_out);
        } else if (op == "S") {
            const uint32_t t = (uint32_t)strtoul(a.at(1).c_str(), NULL, 10);
            const bool ready = a.at(2) == "1";
            device_service_estop(&g_dev, t);
            if (ready && g_dev.settings_out.busy()) {  // storage_service()
                uint8_t addr;
                uint8_t value;
                if (device_settings_write(&g_dev, t, &addr, &value)) {
                    written[0] = addr;
                    written[1] = value;
                }
            }
            g_dev.out.flush_events();
        } else {
            fprintf(stderr, "unknown op %s\n", op.c_str());
            return 2;
        }
        print_out(op.c_str());
        if (op == "T") {
            printf(" %lu %lu", (unsigned long)duty_bits[0], (unsigned long)duty_bits[1]);
        } else if (op == "S") {
            printf(" %d %d", written[0], written[1]);
        }
        if (g_space_mismatch || g_space_next != g_space.size()) {
            printf(" SPACE!");
        }
        printf("\n");
    }
    return 0;
}
