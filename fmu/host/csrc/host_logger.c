/* The host side's fmi2CallbackLogger. FMI 2.0 loggers are variadic (the message is a printf format),
 * which stable Rust cannot define; this shim formats the message and hands it to a Rust sink whose
 * address travels in the component environment, so no Rust symbol has to be exported. Hidden
 * visibility keeps it out of the FMU's exported symbols. */
#include <stdarg.h>
#include <stdio.h>

typedef void (*pida_log_sink)(void *env, const char *instance, int status, const char *category, const char *message);

struct pida_log_env {
    pida_log_sink sink;
};

__attribute__((visibility("hidden"))) void pida_host_logger(void *env, const char *instance, int status,
                                                           const char *category, const char *format, ...) {
    char buffer[8192];
    va_list args;
    if (env == NULL || format == NULL) {
        return;
    }
    va_start(args, format);
    vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    ((struct pida_log_env *)env)->sink(env, instance, status, category, buffer);
}
