/*
 * Readers for the test vectors in testdata/ (testdata/README.md): CSV files with a header
 * row, and the TOML subset of the robot files. Test-only code: it allocates and does I/O,
 * which the core never does. Plain C99, no dependencies.
 *
 * Every reader prints "file:line: message" to stderr and returns non-zero on bad input
 * or when a fixed limit below is exceeded.
 */
#ifndef SS_TEST_VECTORS_H
#define SS_TEST_VECTORS_H

#include <stddef.h>

/* ---- CSV: header row, then rows of the same width; no quoting ---- */

typedef struct {
    char path[512];
    int rows, cols;
    char *text;          /* the whole file, split in place */
    char **names;        /* [cols] header cells */
    char **cells;        /* [rows][cols] cell text */
    double *values;      /* [rows][cols] cell as a number (NaN when not a number) */
    unsigned char *is_number; /* [rows][cols] 1 when the whole cell parsed as a number */
} vec_csv;

/* Read path into table. @return 0, or -1 after printing why. */
int vec_csv_read(const char *path, vec_csv *table);
void vec_csv_free(vec_csv *table);

/* Column index of name, or -1. */
int vec_csv_column(const vec_csv *table, const char *name);

/*
 * Numeric cell of column `name` in row `row` (0 = first data row). A missing column or a
 * non-numeric cell prints the file, line and column, and sets *error (if not NULL) to 1.
 */
double vec_csv_number(const vec_csv *table, int row, const char *name, int *error);

/* Text of a cell ("" for an empty one), NULL (after printing) if the column is missing. */
const char *vec_csv_text(const vec_csv *table, int row, const char *name);

/* ---- TOML subset: key = number | "string" | [numbers]; [table]; [[array-table]]; # comments ---- */

#define VEC_TOML_MAX_ENTRIES 512
#define VEC_TOML_MAX_ARRAY 16
#define VEC_TOML_MAX_NAME 64

typedef enum { VEC_TOML_NUMBER, VEC_TOML_STRING, VEC_TOML_ARRAY } vec_toml_kind;

typedef struct {
    char table[VEC_TOML_MAX_NAME]; /* "" for top-level keys */
    int index;                     /* for [[table]]: 0, 1, ... in file order; -1 for [table] or top level */
    char key[VEC_TOML_MAX_NAME];
    vec_toml_kind kind;
    int is_integer;                /* NUMBER written without '.', 'e' or 'inf'/'nan' */
    double number;
    char string[128];
    double array[VEC_TOML_MAX_ARRAY];
    int array_len;
    int line;
} vec_toml_entry;

typedef struct {
    char path[512];
    vec_toml_entry entries[VEC_TOML_MAX_ENTRIES];
    int count;
    char array_tables[8][VEC_TOML_MAX_NAME]; /* names of [[...]] tables seen */
    int array_table_count[8];               /* how many of each */
    int array_table_kinds;
} vec_toml;

/* Parse path. @return 0, or -1 after printing "file:line: why". */
int vec_toml_read(const char *path, vec_toml *doc);

/* Entry `key` of `table` ("" top level) and array index (-1 unless an array table), or NULL. */
const vec_toml_entry *vec_toml_find(const vec_toml *doc, const char *table, int index, const char *key);

/* Number of [[table]] headers with that name. */
int vec_toml_array_count(const vec_toml *doc, const char *table);

#endif /* SS_TEST_VECTORS_H */
