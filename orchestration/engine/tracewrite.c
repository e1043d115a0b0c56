/* forklift-cosim: the recorder's MCAP chunk in C (engine/trace_writer.py drives it).
 *
 * Why: a /signals message cost the recorder about 10 us in Python (a dict, orjson, a writer call),
 * more than a tick of the native cascade. Here a batch of recorded steps becomes MCAP Message
 * records in one call: orjson has formatted every number of the batch at once (a flat JSON array,
 * the same text it gives each number of a message dict), and tw_rows copies each number after its
 * key into `{"t":...,"<name>":...}`: the bytes orjson would write for the recorder's dict. The
 * chunk's records, its message index and the file's statistics are kept here; Python compresses
 * a full chunk and writes it, and writes everything that is not a message.
 *
 * Records (MCAP, little-endian): opcode u8, length u64, then the fields. Message (0x05): channel
 * u16, sequence u32, log_time u64, publish_time u64, data.
 *
 * Plain C99, no Python headers: it is loaded with ctypes, built with fastloop.c into one library.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

enum { MESSAGE_OPCODE = 0x05, MESSAGE_HEADER = 1 + 8 + 2 + 4 + 8 + 8 };
enum { REAL = 0, INTEGER = 1, BOOLEAN = 2, STRING = 3 };

typedef struct {
    int64_t *entries; /* (log_time, offset in the chunk) pairs */
    int64_t n, capacity;
} Index;

typedef struct {
    uint8_t *data;           /* the chunk in progress, uncompressed records */
    int64_t size, capacity;
    int64_t start_time, end_time, n_messages;  /* of the chunk */
    int32_t n_channels;      /* channel ids 0 .. n_channels - 1 */
    Index *indexes;          /* per channel, of the chunk */
    int64_t *channel_counts; /* per channel, of the file */
    int64_t message_count, first_time, last_time;  /* of the file */
    char *cache_text;        /* the String escaped last (a tracker's path, the same at every step): */
    int64_t cache_capacity;  /* its raw text, and where in the chunk its escaped form is (size < 0: none) */
    int64_t cache_at, cache_size;
} Chunk;

typedef struct {
    int32_t channel;            /* the component's /signals channel; < 0: its steps are not recorded */
    int32_t n_values;           /* inputs + outputs: the tokens after t that the message takes */
    const char *keys;           /* the key texts, concatenated: '{"t":', ',"<name>":' per value */
    const int64_t *key_offsets; /* n_values + 2 offsets into keys: where each key text starts, and the end */
    const int8_t *kinds;        /* per value: REAL, INTEGER, BOOLEAN or STRING (its number: an offset in texts) */
} RowFormat;

Chunk *tw_new(void) {
    Chunk *c = calloc(1, sizeof(Chunk));
    if (c) c->cache_size = -1;
    return c;
}

void tw_free(Chunk *c) {
    if (!c) return;
    for (int32_t i = 0; i < c->n_channels; i++) free(c->indexes[i].entries);
    free(c->indexes);
    free(c->channel_counts);
    free(c->cache_text);
    free(c->data);
    free(c);
}

static int grow(void **memory, int64_t *capacity, int64_t needed, size_t item) {
    if (needed <= *capacity) return 0;
    int64_t capacity2 = *capacity ? *capacity : 64;
    while (capacity2 < needed) capacity2 *= 2;
    void *grown = realloc(*memory, (size_t)capacity2 * item);
    if (!grown) return 1;
    *memory = grown;
    *capacity = capacity2;
    return 0;
}

/* Room for channel ids below n. 0: done; 1: out of memory. */
int tw_channels(Chunk *c, int32_t n) {
    if (n <= c->n_channels) return 0;
    Index *indexes = realloc(c->indexes, (size_t)n * sizeof(Index));
    if (!indexes) return 1;
    c->indexes = indexes;
    int64_t *counts = realloc(c->channel_counts, (size_t)n * sizeof(int64_t));
    if (!counts) return 1;
    c->channel_counts = counts;
    for (int32_t i = c->n_channels; i < n; i++) {
        memset(&c->indexes[i], 0, sizeof(Index));
        c->channel_counts[i] = 0;
    }
    c->n_channels = n;
    return 0;
}

/* Records made elsewhere (a Schema, a Channel), appended as they are. */
int tw_raw(Chunk *c, const uint8_t *bytes, int64_t n) {
    if (grow((void **)&c->data, &c->capacity, c->size + n, 1)) return 1;
    memcpy(c->data + c->size, bytes, (size_t)n);
    c->size += n;
    return 0;
}

static void put(uint8_t *at, uint64_t value, int bytes) {
    for (int b = 0; b < bytes; b++) at[b] = (uint8_t)(value >> (8 * b));
}

/* A Message record's header at c->size (its length is patched by end_message); the index entry. */
static int begin_message(Chunk *c, int32_t channel, int64_t log_time, int64_t room) {
    if (channel < 0 || channel >= c->n_channels) return 2;
    if (grow((void **)&c->data, &c->capacity, c->size + MESSAGE_HEADER + room, 1)) return 1;
    Index *index = &c->indexes[channel];
    if (grow((void **)&index->entries, &index->capacity, 2 * (index->n + 1), sizeof(int64_t))) return 1;
    index->entries[2 * index->n] = log_time;
    index->entries[2 * index->n + 1] = c->size;
    index->n++;
    uint8_t *at = c->data + c->size;
    at[0] = MESSAGE_OPCODE;
    put(at + 9, (uint64_t)channel, 2);
    put(at + 11, 0, 4);
    put(at + 15, (uint64_t)log_time, 8);
    put(at + 23, (uint64_t)log_time, 8);
    if (c->n_messages == 0 || log_time < c->start_time) c->start_time = log_time;
    if (c->n_messages == 0 || log_time > c->end_time) c->end_time = log_time;
    if (c->message_count == 0 || log_time < c->first_time) c->first_time = log_time;
    if (c->message_count == 0 || log_time > c->last_time) c->last_time = log_time;
    c->n_messages++;
    c->message_count++;
    c->channel_counts[channel]++;
    return 0;
}

static void end_message(Chunk *c, int64_t start, int64_t data_size) {
    put(c->data + start + 1, (uint64_t)(MESSAGE_HEADER - 9 + data_size), 8);
    c->size = start + MESSAGE_HEADER + data_size;
}

/* One message with its data. 0: done; 1: out of memory; 2: no such channel. */
int tw_message(Chunk *c, int32_t channel, int64_t log_time, const uint8_t *data, int64_t n) {
    int64_t start = c->size;
    int status = begin_message(c, channel, log_time, n);
    if (status) return status;
    memcpy(c->data + start + MESSAGE_HEADER, data, (size_t)n);
    end_message(c, start, n);
    return 0;
}

/* The next token of a flat JSON array at text[*cursor]: its start and length; the cursor moves past it. */
static const char *token(const char *text, int64_t length, int64_t *cursor, int64_t *size) {
    int64_t at = *cursor;
    if (at < length && (text[at] == '[' || text[at] == ',')) at++;
    const char *start = text + at;
    while (at < length && text[at] != ',' && text[at] != ']') at++;
    *size = (text + at) - start;
    *cursor = at;
    return start;
}

/* A JSON string of text (UTF-8) at out, escaped as orjson escapes: '"', '\\', and the control
 * characters below 0x20 (\b \t \n \f \r, the others \u00XX); everything else as it is. */
static uint8_t *json_string(uint8_t *out, const char *text) {
    static const char hex[] = "0123456789abcdef";
    *out++ = '"';
    for (const unsigned char *at = (const unsigned char *)text; *at; at++) {
        unsigned char ch = *at;
        if (ch == '"' || ch == '\\') {
            *out++ = '\\';
            *out++ = ch;
        } else if (ch < 0x20) {
            const char *short_form = ch == '\b' ? "b" : ch == '\t' ? "t" : ch == '\n' ? "n" : ch == '\f' ? "f"
                                     : ch == '\r' ? "r" : NULL;
            *out++ = '\\';
            if (short_form) {
                *out++ = (uint8_t)short_form[0];
            } else {
                memcpy(out, "u00", 3);
                out += 3;
                *out++ = (uint8_t)hex[ch >> 4];
                *out++ = (uint8_t)hex[ch & 15];
            }
        } else {
            *out++ = ch;
        }
    }
    *out++ = '"';
    return out;
}

/* A String's JSON at out: copied from the chunk when it is the one escaped last, else escaped (and
 * remembered). NULL: out of memory. */
static uint8_t *string_value(Chunk *c, uint8_t *out, const char *text) {
    if (c->cache_size >= 0 && strcmp(c->cache_text, text) == 0) {
        memcpy(out, c->data + c->cache_at, (size_t)c->cache_size);
        return out + c->cache_size;
    }
    int64_t length = (int64_t)strlen(text) + 1;
    if (length > c->cache_capacity) {
        char *grown = realloc(c->cache_text, (size_t)length);
        if (!grown) return NULL;
        c->cache_text = grown;
        c->cache_capacity = length;
    }
    memcpy(c->cache_text, text, (size_t)length);
    uint8_t *end = json_string(out, text);
    c->cache_at = out - c->data;
    c->cache_size = end - out;
    return end;
}

/* The String a STRING token (its offset, as orjson wrote the number) stands for; "" if out of range. */
static const char *text_of(const char *value, int64_t size, const char *texts, int64_t texts_size) {
    int64_t offset = 0;
    for (int64_t i = 0; i < size && value[i] >= '0' && value[i] <= '9'; i++) offset = 10 * offset + (value[i] - '0');
    return offset < texts_size ? texts + offset : "";
}

/* Rows [*row, n_rows) of a batch: text is orjson's flat array of the rows, row_tokens numbers each
 * (t, then the component's values, then padding). Row r is of format formats[positions[r]] unless
 * channels[r] < 0 (a row kept for the scene only: its tokens are skipped). Stops after the message
 * that fills the chunk to chunk_size. Returns 0 when every row is done, 3 when the chunk is full (the
 * caller writes it out and calls again), 1 out of memory, 2 a bad channel; *row and *cursor say where
 * to go on. */
int tw_rows(Chunk *c, const char *text, int64_t length, int64_t *cursor, int64_t *row, int64_t n_rows,
            int64_t row_tokens, const int32_t *positions, const int32_t *channels, const int64_t *log_times,
            const RowFormat *formats, const char *texts, int64_t texts_size, int64_t chunk_size) {
    for (; *row < n_rows; (*row)++) {
        int64_t r = *row, size = 0, used = 0;
        if (channels[r] < 0) {
            for (int64_t t = 0; t < row_tokens; t++) token(text, length, cursor, &size);
            continue;
        }
        const RowFormat *format = &formats[positions[r]];
        /* room: the keys, and at most the row's text itself (every token plus its separator) */
        int64_t begin = *cursor, scan = *cursor;
        int64_t room = format->key_offsets[format->n_values + 1] + 8 * (format->n_values + 1) + 1;
        for (int64_t t = 0; t < row_tokens; t++) {
            const char *value = token(text, length, &scan, &size);
            if (t >= 1 && t <= format->n_values && format->kinds[t - 1] == STRING)  /* escaped: 6 bytes a byte at most */
                room += 6 * (int64_t)strlen(text_of(value, size, texts, texts_size)) + 2 + (c->cache_size > 0 ? c->cache_size : 0);
        }
        room += scan - begin;
        int64_t start = c->size;
        int status = begin_message(c, channels[r], log_times[r], room);
        if (status) return status;
        uint8_t *out = c->data + start + MESSAGE_HEADER, *at = out;
        for (int64_t v = 0; v <= format->n_values; v++) {
            int64_t key = format->key_offsets[v];
            memcpy(at, format->keys + key, (size_t)(format->key_offsets[v + 1] - key));
            at += format->key_offsets[v + 1] - key;
            const char *value = token(text, length, cursor, &size);
            int kind = v == 0 ? REAL : format->kinds[v - 1];
            if (kind == STRING) {
                at = string_value(c, at, text_of(value, size, texts, texts_size));
                if (!at) return 1;
            } else if (kind == BOOLEAN) {
                int is_false = (size == 3 && memcmp(value, "0.0", 3) == 0) || (size == 4 && memcmp(value, "-0.0", 4) == 0);
                memcpy(at, is_false ? "false" : "true", is_false ? 5 : 4);
                at += is_false ? 5 : 4;
            } else {
                if (kind == INTEGER && size > 2 && memcmp(value + size - 2, ".0", 2) == 0) size -= 2;
                memcpy(at, value, (size_t)size);
                at += size;
            }
            used++;
        }
        *at++ = '}';
        for (; used < row_tokens; used++) token(text, length, cursor, &size);  /* the padding */
        end_message(c, start, at - out);
        if (c->size >= chunk_size) {
            (*row)++;
            return 3;
        }
    }
    return 0;
}

/* After Python has written the chunk out: start the next one empty. */
void tw_reset(Chunk *c) {
    c->size = 0;
    c->cache_size = -1;  /* its escaped form left with the chunk */
    c->n_messages = 0;
    c->start_time = c->end_time = 0;
    for (int32_t i = 0; i < c->n_channels; i++) c->indexes[i].n = 0;
}
