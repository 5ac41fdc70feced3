/*
 * WitMotion WT901 serial protocol (docs/wt901.md): streaming packet parser, packet encoder
 * and command encoder.
 *
 * Parser invariant: parser->length bytes of one candidate packet are held in
 * parser->buffer and, when length > 0, buffer[0] is the 0x55 header. A candidate whose
 * checksum fails is not dropped whole: the held bytes after its header are rescanned for
 * the next 0x55, which becomes the new candidate, so a real packet that begins inside a
 * false candidate (garbage containing 0x55, or a packet cut short on the wire) is still
 * found. Every byte is therefore either part of a returned packet, counted in
 * bytes_skipped, or held for the next call.
 */
#include "snakesense/ss_wt901.h"

#include <string.h>

static uint8_t checksum(const uint8_t *bytes) {
    unsigned sum = 0;
    int k;
    for (k = 0; k < SS_WT901_PACKET_SIZE - 1; ++k) sum += bytes[k];
    return (uint8_t)(sum & 0xFFu);
}

static int16_t word_le(const uint8_t *bytes) {
    const unsigned u = (unsigned)bytes[0] | ((unsigned)bytes[1] << 8);
    /* Two's complement without implementation-defined conversion. */
    return u >= 0x8000u ? (int16_t)((long)u - 0x10000L) : (int16_t)u;
}

static int known_type(uint8_t type) {
    switch (type) {
    case SS_WT901_TIME:
    case SS_WT901_ACCEL:
    case SS_WT901_GYRO:
    case SS_WT901_ANGLE:
    case SS_WT901_MAG:
    case SS_WT901_QUATERNION: return 1;
    default: return 0;
    }
}

void ss_wt901_parser_initialise(ss_wt901_parser *parser) {
    if (parser != NULL) memset(parser, 0, sizeof *parser);
}

/* After a failed candidate: keep the held bytes from the next 0x55 on, skip the rest. */
static void resynchronise(ss_wt901_parser *parser) {
    uint8_t k;
    for (k = 1; k < parser->length; ++k)
        if (parser->buffer[k] == SS_WT901_HEADER) break;
    parser->bytes_skipped += k;
    parser->length = (uint8_t)(parser->length - k);
    memmove(parser->buffer, parser->buffer + k, parser->length);
}

size_t ss_wt901_parse(ss_wt901_parser *parser, const uint8_t *data, size_t size, ss_wt901_packet *packet,
                      int *complete) {
    size_t used = 0;
    if (complete != NULL) *complete = 0;
    if (parser == NULL || packet == NULL || complete == NULL || (data == NULL && size > 0)) return 0;
    if (parser->length > SS_WT901_PACKET_SIZE - 1 ||
        (parser->length > 0 && parser->buffer[0] != SS_WT901_HEADER))
        parser->length = 0; /* a corrupted state never reads past the buffer */
    while (used < size) {
        size_t take;
        if (parser->length == 0) {
            const uint8_t *start = (const uint8_t *)memchr(data + used, SS_WT901_HEADER, size - used);
            const size_t skip = start == NULL ? size - used : (size_t)(start - (data + used));
            parser->bytes_skipped += (uint32_t)skip;
            used += skip;
            if (start == NULL) break;
            parser->buffer[0] = SS_WT901_HEADER;
            parser->length = 1;
            ++used;
            continue;
        }
        take = (size_t)(SS_WT901_PACKET_SIZE - parser->length);
        if (take > size - used) take = size - used;
        memcpy(parser->buffer + parser->length, data + used, take);
        parser->length = (uint8_t)(parser->length + take);
        used += take;
        if (parser->length < SS_WT901_PACKET_SIZE) break;
        if (checksum(parser->buffer) == parser->buffer[SS_WT901_PACKET_SIZE - 1]) {
            int k;
            packet->type = parser->buffer[1];
            for (k = 0; k < 8; ++k) packet->data[k] = parser->buffer[2 + k];
            for (k = 0; k < 4; ++k) packet->word[k] = word_le(parser->buffer + 2 + 2 * k);
            parser->length = 0;
            ++parser->packets;
            if (!known_type(packet->type)) ++parser->unknown_types;
            *complete = 1;
            return used;
        }
        ++parser->checksum_errors;
        resynchronise(parser);
    }
    return used;
}

void ss_wt901_encode(uint8_t type, const int16_t word[4], uint8_t out[SS_WT901_PACKET_SIZE]) {
    int k;
    out[0] = SS_WT901_HEADER;
    out[1] = type;
    for (k = 0; k < 4; ++k) {
        const unsigned u = (unsigned)(uint16_t)word[k];
        out[2 + 2 * k] = (uint8_t)(u & 0xFFu);
        out[3 + 2 * k] = (uint8_t)(u >> 8);
    }
    out[SS_WT901_PACKET_SIZE - 1] = checksum(out);
}

void ss_wt901_command(uint8_t reg, uint16_t value, uint8_t out[5]) {
    out[0] = 0xFF;
    out[1] = 0xAA;
    out[2] = reg;
    out[3] = (uint8_t)(value & 0xFFu);
    out[4] = (uint8_t)(value >> 8);
}
