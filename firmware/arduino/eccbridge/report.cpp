// Outgoing frames (see report.h). Plain C++.
#include "report.h"

void EventQueue::push(uint32_t t_us, uint8_t event, uint8_t wheel, uint16_t detail) {
    if (count >= CAP) {
        if (dropped != 0xFF) {
            ++dropped;
        }
        return;
    }
    MsgEvent& e = ev[(uint8_t)(head + count) % CAP];
    e.t_us = t_us;
    e.event = event;
    e.wheel = wheel;
    e.detail = detail;
    ++count;
}

void Reporter::send(const uint8_t* frame, size_t n) {
    if (n != 0) {
        serial_write(frame, (uint8_t)n);
        ++tx_seq;
    }
}

void Reporter::ack(uint16_t cmd_seq, uint8_t cmd_type, int32_t value) {
    MsgAck m;
    m.cmd_seq = cmd_seq;
    m.cmd_type = cmd_type;
    m.reserved = 0;
    m.value = value;
    uint8_t buf[PROTO_MAX_FRAME];
    send(buf, encode_ack(m, tx_seq, 0, buf, sizeof buf));
}

void Reporter::nack(uint16_t cmd_seq, uint8_t cmd_type, uint8_t error, int32_t detail) {
    MsgNack m;
    m.cmd_seq = cmd_seq;
    m.cmd_type = cmd_type;
    m.error = error;
    m.detail = detail;
    uint8_t buf[PROTO_MAX_FRAME];
    send(buf, encode_nack(m, tx_seq, 0, buf, sizeof buf));
}

void Reporter::hello_reply(const MsgHelloReply& m) {
    uint8_t buf[PROTO_MAX_FRAME];
    send(buf, encode_hello_reply(m, tx_seq, 0, buf, sizeof buf));
}

bool Reporter::telemetry(const MsgTelemetry& m) {
    if (serial_tx_space() < proto_wire_size(PL_TELEMETRY) + ECCB_TX_RESERVE) {
        return false;
    }
    uint8_t buf[PROTO_MAX_FRAME];
    send(buf, encode_telemetry(m, tx_seq, 0, buf, sizeof buf));
    return true;
}

void Reporter::flush_events() {
    while (events.count != 0 && serial_tx_space() >= proto_wire_size(PL_EVENT)) {
        uint8_t buf[PROTO_MAX_FRAME];
        send(buf, encode_event(events.ev[events.head], tx_seq, 0, buf, sizeof buf));
        events.head = (uint8_t)((events.head + 1) % EventQueue::CAP);
        --events.count;
    }
}
