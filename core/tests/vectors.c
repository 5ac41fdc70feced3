/* Readers for testdata/ (see vectors.h). */
#include "vectors.h"

#include <ctype.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- helpers ---- */

static void copy_name(char *dst, size_t size, const char *src) {
    size_t n = strlen(src);
    if (n >= size) n = size - 1;
    memcpy(dst, src, n);
    dst[n] = '\0';
}

/* Whole file as a NUL-terminated string, or NULL after printing why. */
static char *read_all(const char *path, size_t *length) {
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    size_t size = 0, used = 0, got;
    if (f == NULL) {
        fprintf(stderr, "%s: cannot open: %s\n", path, strerror(errno));
        return NULL;
    }
    for (;;) {
        if (used + 4096 + 1 > size) {
            char *bigger;
            size = size ? 2 * size : 65536;
            bigger = (char *)realloc(buf, size);
            if (bigger == NULL) {
                fprintf(stderr, "%s: out of memory\n", path);
                free(buf);
                fclose(f);
                return NULL;
            }
            buf = bigger;
        }
        got = fread(buf + used, 1, 4096, f);
        used += got;
        if (got < 4096) break;
    }
    if (ferror(f)) {
        fprintf(stderr, "%s: read error\n", path);
        free(buf);
        fclose(f);
        return NULL;
    }
    fclose(f);
    buf[used] = '\0';
    if (strlen(buf) != used) {
        fprintf(stderr, "%s: contains a NUL byte\n", path);
        free(buf);
        return NULL;
    }
    *length = used;
    return buf;
}

/* Parse all of s as a double (strtod's syntax, which includes nan and inf). */
static int parse_number(const char *s, double *out) {
    char *end;
    if (*s == '\0' || isspace((unsigned char)*s)) return 0;
    errno = 0;
    *out = strtod(s, &end);
    if (*end != '\0') return 0;
    if (errno == ERANGE && fabs(*out) > 1.0) return 0; /* overflow; underflow to subnormal is fine */
    return 1;
}

/* ---- CSV ---- */

/* Split text in place into lines; returns the count, fills line starts (may be NULL to count). */
static int split_lines(char *text, char **starts) {
    int count = 0;
    char *p = text;
    while (*p != '\0') {
        char *eol = strchr(p, '\n');
        if (starts != NULL) starts[count] = p;
        ++count;
        if (eol == NULL) break;
        if (starts != NULL) {
            *eol = '\0';
            if (eol > p && eol[-1] == '\r') eol[-1] = '\0';
        }
        p = eol + 1;
    }
    return count;
}

/* Split a line at commas in place; returns the field count (fills fields up to max). */
static int split_fields(char *line, char **fields, int max) {
    int count = 0;
    char *p = line;
    for (;;) {
        char *comma = strchr(p, ',');
        if (count < max) fields[count] = p;
        ++count;
        if (comma == NULL) break;
        *comma = '\0';
        p = comma + 1;
    }
    return count;
}

void vec_csv_free(vec_csv *t) {
    free(t->text);
    free(t->names);
    free(t->cells);
    free(t->values);
    free(t->is_number);
    memset(t, 0, sizeof *t);
}

int vec_csv_read(const char *path, vec_csv *t) {
    size_t length;
    char **lines = NULL;
    int nlines, r, c;
    memset(t, 0, sizeof *t);
    copy_name(t->path, sizeof t->path, path);
    t->text = read_all(path, &length);
    if (t->text == NULL) return -1;
    {   /* count lines on a copy-free pass, then split */
        int upper = 1;
        size_t i;
        for (i = 0; i < length; ++i) upper += t->text[i] == '\n';
        lines = (char **)malloc(sizeof *lines * (size_t)upper);
        if (lines == NULL) goto oom;
    }
    nlines = split_lines(t->text, lines);
    while (nlines > 0 && lines[nlines - 1][0] == '\0') --nlines; /* trailing blank lines */
    if (nlines < 1) {
        fprintf(stderr, "%s: empty file (no header)\n", path);
        goto fail;
    }
    {
        /* header: count first, then store */
        char *probe = lines[0];
        int cols = 1;
        for (; *probe; ++probe) cols += *probe == ',';
        t->cols = cols;
        t->rows = nlines - 1;
        t->names = (char **)malloc(sizeof *t->names * (size_t)cols);
        t->cells = (char **)malloc(sizeof *t->cells * (size_t)cols * (size_t)(t->rows > 0 ? t->rows : 1));
        t->values = (double *)malloc(sizeof *t->values * (size_t)cols * (size_t)(t->rows > 0 ? t->rows : 1));
        t->is_number = (unsigned char *)malloc((size_t)cols * (size_t)(t->rows > 0 ? t->rows : 1));
        if (t->names == NULL || t->cells == NULL || t->values == NULL || t->is_number == NULL) goto oom;
        split_fields(lines[0], t->names, cols);
        for (c = 0; c < cols; ++c) {
            int k;
            if (t->names[c][0] == '\0') {
                fprintf(stderr, "%s:1: column %d has an empty name\n", path, c + 1);
                goto fail;
            }
            for (k = 0; k < c; ++k) {
                if (strcmp(t->names[k], t->names[c]) == 0) {
                    fprintf(stderr, "%s:1: column \"%s\" appears twice\n", path, t->names[c]);
                    goto fail;
                }
            }
        }
    }
    for (r = 0; r < t->rows; ++r) {
        char **row = t->cells + (size_t)r * (size_t)t->cols;
        int got = split_fields(lines[r + 1], row, t->cols);
        if (got != t->cols) {
            fprintf(stderr, "%s:%d: %d fields, the header has %d\n", path, r + 2, got, t->cols);
            goto fail;
        }
        for (c = 0; c < t->cols; ++c) {
            size_t at = (size_t)r * (size_t)t->cols + (size_t)c;
            double v;
            t->is_number[at] = (unsigned char)parse_number(row[c], &v);
            t->values[at] = t->is_number[at] ? v : NAN;
        }
    }
    free(lines);
    return 0;
oom:
    fprintf(stderr, "%s: out of memory\n", path);
fail:
    free(lines);
    vec_csv_free(t);
    return -1;
}

int vec_csv_column(const vec_csv *t, const char *name) {
    int c;
    for (c = 0; c < t->cols; ++c) {
        if (strcmp(t->names[c], name) == 0) return c;
    }
    return -1;
}

double vec_csv_number(const vec_csv *t, int row, const char *name, int *error) {
    const int c = vec_csv_column(t, name);
    size_t at;
    if (c < 0) {
        fprintf(stderr, "%s: no column \"%s\"\n", t->path, name);
        if (error != NULL) *error = 1;
        return NAN;
    }
    if (row < 0 || row >= t->rows) {
        fprintf(stderr, "%s: row %d out of range (%d rows)\n", t->path, row, t->rows);
        if (error != NULL) *error = 1;
        return NAN;
    }
    at = (size_t)row * (size_t)t->cols + (size_t)c;
    if (!t->is_number[at]) {
        fprintf(stderr, "%s:%d: column \"%s\": \"%s\" is not a number\n", t->path, row + 2, name, t->cells[at]);
        if (error != NULL) *error = 1;
        return NAN;
    }
    return t->values[at];
}

const char *vec_csv_text(const vec_csv *t, int row, const char *name) {
    const int c = vec_csv_column(t, name);
    if (c < 0 || row < 0 || row >= t->rows) {
        fprintf(stderr, "%s: no cell \"%s\" in row %d\n", t->path, name, row);
        return NULL;
    }
    return t->cells[(size_t)row * (size_t)t->cols + (size_t)c];
}

/* ---- TOML subset ---- */

static char *trim(char *s) {
    char *end;
    while (isspace((unsigned char)*s)) ++s;
    end = s + strlen(s);
    while (end > s && isspace((unsigned char)end[-1])) *--end = '\0';
    return s;
}

static int bare_key_ok(const char *s) {
    if (*s == '\0') return 0;
    for (; *s; ++s) {
        if (!(isalnum((unsigned char)*s) || *s == '_' || *s == '-')) return 0;
    }
    return 1;
}

/* Cut a comment that starts outside a string. */
static void strip_comment(char *line) {
    int in_string = 0;
    for (; *line; ++line) {
        if (*line == '"') in_string = !in_string;
        else if (*line == '#' && !in_string) {
            *line = '\0';
            return;
        }
    }
}

static int toml_number(const char *s, double *v, int *is_integer) {
    const char *p = s;
    if (!parse_number(s, v)) return 0;
    if (*p == '+' || *p == '-') ++p;
    *is_integer = *p != '\0';
    for (; *p; ++p) {
        if (!isdigit((unsigned char)*p)) *is_integer = 0;
    }
    return 1;
}

#define TOML_FAIL(...)                                 \
    do {                                               \
        fprintf(stderr, "%s:%d: ", path, line_no);     \
        fprintf(stderr, __VA_ARGS__);                  \
        fputc('\n', stderr);                           \
        goto fail;                                     \
    } while (0)

int vec_toml_read(const char *path, vec_toml *doc) {
    size_t length;
    char *text = read_all(path, &length);
    char *p, *next;
    char table[VEC_TOML_MAX_NAME] = "";
    int index = -1, line_no = 0;
    memset(doc, 0, sizeof *doc);
    copy_name(doc->path, sizeof doc->path, path);
    if (text == NULL) return -1;
    for (p = text; p != NULL; p = next) {
        char *line, *eq, *key, *value;
        vec_toml_entry *e;
        int k;
        next = strchr(p, '\n');
        if (next != NULL) *next++ = '\0';
        ++line_no;
        strip_comment(p);
        line = trim(p);
        if (*line == '\0') continue;
        if (line[0] == '[') {
            const int array = line[1] == '[';
            const size_t len = strlen(line);
            char *name;
            if (array ? (len < 5 || strcmp(line + len - 2, "]]") != 0) : (len < 3 || line[len - 1] != ']'))
                TOML_FAIL("malformed table header \"%s\"", line);
            line[len - (array ? 2 : 1)] = '\0';
            name = trim(line + (array ? 2 : 1));
            if (!bare_key_ok(name) || strlen(name) >= VEC_TOML_MAX_NAME) TOML_FAIL("bad table name \"%s\"", name);
            copy_name(table, sizeof table, name);
            if (array) {
                for (k = 0; k < doc->array_table_kinds; ++k) {
                    if (strcmp(doc->array_tables[k], name) == 0) break;
                }
                if (k == doc->array_table_kinds) {
                    if (k == 8) TOML_FAIL("too many kinds of array tables");
                    copy_name(doc->array_tables[k], VEC_TOML_MAX_NAME, name);
                    doc->array_table_kinds++;
                }
                index = doc->array_table_count[k]++;
            } else {
                for (k = 0; k < doc->array_table_kinds; ++k) {
                    if (strcmp(doc->array_tables[k], name) == 0) TOML_FAIL("[%s] is also an array table", name);
                }
                for (k = 0; k < doc->count; ++k) {
                    if (strcmp(doc->entries[k].table, name) == 0) TOML_FAIL("table [%s] defined twice", name);
                }
                index = -1;
            }
            continue;
        }
        eq = strchr(line, '=');
        if (eq == NULL) TOML_FAIL("expected key = value, got \"%s\"", line);
        *eq = '\0';
        key = trim(line);
        value = trim(eq + 1);
        if (!bare_key_ok(key) || strlen(key) >= VEC_TOML_MAX_NAME) TOML_FAIL("bad key \"%s\"", key);
        if (vec_toml_find(doc, table, index, key) != NULL) TOML_FAIL("key \"%s\" given twice", key);
        if (doc->count == VEC_TOML_MAX_ENTRIES) TOML_FAIL("more than %d keys", VEC_TOML_MAX_ENTRIES);
        e = &doc->entries[doc->count];
        memset(e, 0, sizeof *e);
        copy_name(e->table, sizeof e->table, table);
        copy_name(e->key, sizeof e->key, key);
        e->index = index;
        e->line = line_no;
        if (value[0] == '"') {
            const size_t len = strlen(value);
            if (len < 2 || value[len - 1] != '"') TOML_FAIL("key \"%s\": unterminated string", key);
            value[len - 1] = '\0';
            if (strchr(value + 1, '"') != NULL || strchr(value + 1, '\\') != NULL)
                TOML_FAIL("key \"%s\": quotes and escapes inside strings are not supported", key);
            if (len - 2 >= sizeof e->string) TOML_FAIL("key \"%s\": string too long", key);
            e->kind = VEC_TOML_STRING;
            copy_name(e->string, sizeof e->string, value + 1);
        } else if (value[0] == '[') {
            const size_t len = strlen(value);
            char *item, *body;
            if (value[len - 1] != ']') TOML_FAIL("key \"%s\": unterminated array (one line only)", key);
            value[len - 1] = '\0';
            body = trim(value + 1);
            e->kind = VEC_TOML_ARRAY;
            if (*body != '\0') {
                for (item = body;; ) {
                    char *comma = strchr(item, ',');
                    int is_int;
                    if (comma != NULL) *comma = '\0';
                    item = trim(item);
                    if (*item == '\0' && comma == NULL && e->array_len > 0) break; /* trailing comma */
                    if (e->array_len == VEC_TOML_MAX_ARRAY) TOML_FAIL("key \"%s\": array too long", key);
                    if (!toml_number(item, &e->array[e->array_len], &is_int))
                        TOML_FAIL("key \"%s\": array item \"%s\" is not a number", key, item);
                    e->array_len++;
                    if (comma == NULL) break;
                    item = comma + 1;
                }
            }
        } else {
            e->kind = VEC_TOML_NUMBER;
            if (!toml_number(value, &e->number, &e->is_integer))
                TOML_FAIL("key \"%s\": \"%s\" is not a number, string or array", key, value);
        }
        doc->count++;
    }
    free(text);
    return 0;
fail:
    free(text);
    return -1;
}

const vec_toml_entry *vec_toml_find(const vec_toml *doc, const char *table, int index, const char *key) {
    int k;
    for (k = 0; k < doc->count; ++k) {
        const vec_toml_entry *e = &doc->entries[k];
        if (e->index == index && strcmp(e->table, table) == 0 && strcmp(e->key, key) == 0) return e;
    }
    return NULL;
}

int vec_toml_array_count(const vec_toml *doc, const char *table) {
    int k;
    for (k = 0; k < doc->array_table_kinds; ++k) {
        if (strcmp(doc->array_tables[k], table) == 0) return doc->array_table_count[k];
    }
    return 0;
}
