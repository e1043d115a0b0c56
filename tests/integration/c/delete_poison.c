/* A write-after-delete detector for C++ memory, preloaded into a test process.
 *
 *   gcc -shared -fPIC -O1 -o delete_poison.so delete_poison.c -lpthread
 *   LD_PRELOAD=$PWD/delete_poison.so python ...
 *
 * Every C++ operator delete (all four variants) fills the block with a poison byte and keeps it,
 * never freeing it, so no later allocation can reuse it. After the last library destructor (the
 * FMUs' binaries, Python's extension modules, libstdc++) it checks that each kept block still
 * holds its poison. A write into deleted memory, from the exit handlers
 * or the destructors included, then fails the process deterministically: it prints
 * "delete_poison: N of M deleted blocks were written after delete" with the first few blocks'
 * sizes and offsets on stderr, and exits with code 97.
 *
 * Why: pythonfmu 0.7's export library releases its interpreter state twice at exit (a
 * __cxa_atexit shared_ptr destructor deletes the 128-byte control block, then an ELF destructor
 * decrements the use count inside it). glibc aborts on that only when its bins happen to hold the
 * block ("corrupted double-linked list", a few exits in a hundred); here the decrement changes the
 * poison at every exit. tests/integration/test_process_health.py uses it on a campaign worker.
 *
 * Python objects and numpy arrays are malloc'd, not new'd: only C++ code (pythonfmu's library,
 * libstdc++) pays the kept memory, a few kilobytes per FMI call through pythonfmu's own path.
 */
#define _GNU_SOURCE
#include <malloc.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#define POISON 0x5a

typedef struct {
    unsigned char *block;
    size_t size;
} Kept;

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static Kept *kept;
static size_t n_kept, capacity;

static void keep(void *pointer, size_t size) {
    if (!pointer) return;
    if (!size) size = malloc_usable_size(pointer);
    memset(pointer, POISON, size);
    pthread_mutex_lock(&lock);
    if (n_kept == capacity) {
        size_t grown = capacity ? 2 * capacity : 4096;
        Kept *bigger = realloc(kept, grown * sizeof *kept);
        if (!bigger) { /* out of memory: free this one for real, unchecked */
            pthread_mutex_unlock(&lock);
            free(pointer);
            return;
        }
        kept = bigger;
        capacity = grown;
    }
    kept[n_kept++] = (Kept){pointer, size};
    pthread_mutex_unlock(&lock);
}

/* operator delete(void*), (void*, size_t), delete[](void*), delete[](void*, size_t) */
void _ZdlPv(void *pointer) { keep(pointer, 0); }
void _ZdlPvm(void *pointer, size_t size) { keep(pointer, size); }
void _ZdaPv(void *pointer) { keep(pointer, 0); }
void _ZdaPvm(void *pointer, size_t size) { keep(pointer, size); }

static void check_kept(void *unused) {
    (void)unused;
    size_t written = 0;
    char line[256];
    for (size_t k = 0; k < n_kept; k++) {
        const unsigned char *block = kept[k].block;
        size_t offset = 0;
        while (offset < kept[k].size && block[offset] == POISON) offset++;
        if (offset == kept[k].size) continue;
        if (written++ < 5) {
            int n = snprintf(line, sizeof line, "delete_poison: a %zu-byte block was written at offset %zu after delete\n",
                             kept[k].size, offset);
            if (n > 0) (void)!write(2, line, (size_t)n);
        }
    }
    if (written) {
        int n = snprintf(line, sizeof line, "delete_poison: %zu of %zu deleted blocks were written after delete\n",
                         written, n_kept);
        if (n > 0) (void)!write(2, line, (size_t)n);
        _exit(97);
    }
}

/* ld.so runs this constructor before libc registers ld.so's own exit handler (_dl_fini, which
 * calls every library's destructors). Exit handlers run in reverse order, so check_kept runs after
 * all of them. It is registered without a DSO handle: this library's own destructor (the first to
 * run, right after the program's) would otherwise run it early, through __cxa_finalize. */
extern int __cxa_atexit(void (*function)(void *), void *argument, void *dso_handle);

__attribute__((constructor)) static void register_check(void) { __cxa_atexit(check_kept, NULL, NULL); }
