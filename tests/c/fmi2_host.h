/* What the test C hosts share (tests/interop/c/fmu_host.c, tests/native/c/system_host.c): the FMI 2.0
 * types from the standard's headers (fmus/native/fmi2), the logger, symbol resolution, the status check,
 * loading an unzipped FMU's linux64 binary, and the count of libpython mappings in this process.
 * Header only (static inline functions): each host is one C file. Compile a host with
 *   cc -I fmus/native/fmi2 -I tests/c -o HOST HOST.c -ldl
 * host_name (each host's own, for its messages) must be defined before this header is included. */
#ifndef FMI2_HOST_H
#define FMI2_HOST_H

#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

/* The FMU's messages of status warning and worse, on stderr: "[instance category status] message". */
static inline void host_logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                        fmi2String message, ...) {
    (void)env;
    if (status < fmi2Warning) return;
    va_list args;
    va_start(args, message);
    fprintf(stderr, "[%s %s %d] ", instance, category, (int)status);
    vfprintf(stderr, message, args);
    fputc('\n', stderr);
    va_end(args);
}

/* A function of the FMU's binary; exit 2 when it is missing. */
static inline void *host_resolve(void *library, const char *name) {
    void *symbol = dlsym(library, name);
    if (!symbol) {
        fprintf(stderr, "%s: %s not found: %s\n", host_name, name, dlerror());
        exit(2);
    }
    return symbol;
}

/* Exit 1 when an FMI call returned worse than fmi2Warning. */
static inline void host_check(fmi2Status status, const char *model, const char *call) {
    if (status > fmi2Warning) {
        fprintf(stderr, "%s: %s%s%s returned status %d\n", host_name, model ? model : "", model ? ": " : "", call,
                (int)status);
        exit(1);
    }
}

/* dlopen DIR/binaries/linux64/MODEL.so (RTLD_NOW | mode); resources gets the FMU's resource URI. Exit 2 when
 * it does not load. */
static inline void *host_load(const char *dir, const char *model, int mode, char resources[PATH_MAX + 16]) {
    char binary[PATH_MAX];
    snprintf(binary, sizeof binary, "%s/binaries/linux64/%s.so", dir, model);
    snprintf(resources, PATH_MAX + 16, "file://%s/resources", dir);
    void *library = dlopen(binary, RTLD_NOW | mode);
    if (!library) {
        fprintf(stderr, "%s: cannot load %s: %s\n", host_name, binary, dlerror());
        exit(2);
    }
    return library;
}

/* The mapped files of this process whose name holds "libpython" (/proc/self/maps). */
static inline int host_libpython_mappings(void) {
    FILE *maps = fopen("/proc/self/maps", "r");
    char line[PATH_MAX + 128];
    int found = 0;
    while (maps && fgets(line, sizeof line, maps)) found += strstr(line, "libpython") != NULL;
    if (maps) fclose(maps);
    return found;
}

#endif
