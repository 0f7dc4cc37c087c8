/* A plain FMI 2.0 co-simulation host in C, as importers written in C, C++ or Java load FMUs:
 * dlopen(RTLD_NOW | RTLD_LOCAL), no libpython linked or preloaded. The tests compile it against
 * fmpy's FMI 2 headers (tests/exchange/test_hosts.py).
 *
 *   qf_c_host [--threads] [--print-prefix] JOB [JOB ...]
 *
 * JOB is one argument, fields separated by '|':
 *   unzipped FMU folder | model identifier | GUID | t_end | step | output CSV | vr,vr,...
 * The jobs run one after the other in this process (each loaded, run, freed), or with
 * --threads each in its own thread, all calling fmi2Instantiate at the same moment.
 * Time follows fmpy.simulate_fmu: t_k = k * step, each step from t_k to t_{k+1}; the outputs
 * (Real value references) are written after initialisation and after every step with 17
 * significant digits. With --print-prefix, after the jobs it prints the sys.prefix of the
 * interpreter the FMUs started (through the symbols the loader made global). Exit 0 when
 * every job ran, 1 otherwise.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

struct job {
    char *dir, *model, *guid, *out;
    double t_end, step;
    fmi2ValueReference vr[512];
    size_t n_vr;
    int ok;
    char name[64];
};

static pthread_barrier_t barrier;
static int use_barrier;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    char text[8192];
    va_list ap;
    va_start(ap, message);
    vsnprintf(text, sizeof text, message, ap);
    va_end(ap);
    fprintf(stderr, "[%d] %s %s: %s\n", (int)status, instance ? instance : "",
            category ? category : "", text);
}

#define SYM(T, name)                                                                        \
    T *name = (T *)dlsym(lib, #name);                                                      \
    if (!name) {                                                                           \
        fprintf(stderr, "%s: no symbol %s\n", j->model, #name);                             \
        return NULL;                                                                       \
    }

static void *run(void *arg)
{
    struct job *j = arg;
    char path[4096];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", j->dir, j->model);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
        if (use_barrier) pthread_barrier_wait(&barrier);
        return NULL;
    }
    SYM(fmi2InstantiateTYPE, fmi2Instantiate)
    SYM(fmi2FreeInstanceTYPE, fmi2FreeInstance)
    SYM(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    SYM(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    SYM(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    SYM(fmi2DoStepTYPE, fmi2DoStep)
    SYM(fmi2GetRealTYPE, fmi2GetReal)
    SYM(fmi2TerminateTYPE, fmi2Terminate)
    char uri[4200];
    snprintf(uri, sizeof uri, "file://%s/resources", j->dir);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    if (use_barrier) pthread_barrier_wait(&barrier);
    fmi2Component c = fmi2Instantiate(j->name, fmi2CoSimulation, j->guid, uri, &cb, fmi2False,
                                      fmi2False);
    if (!c) {
        fprintf(stderr, "%s: fmi2Instantiate returned NULL\n", j->model);
        return NULL;
    }
    FILE *f = fopen(j->out, "w");
    int ok = f != NULL;
    ok = ok && fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2True, j->t_end) == fmi2OK;
    ok = ok && fmi2EnterInitializationMode(c) == fmi2OK;
    ok = ok && fmi2ExitInitializationMode(c) == fmi2OK;
    double values[512];
    long n = (long)(j->t_end / j->step + 0.5);
    for (long k = 0; ok && k <= n; k++) {
        double t = k * j->step;
        if (k > 0) {
            double t_prev = (k - 1) * j->step;
            ok = fmi2DoStep(c, t_prev, t - t_prev, fmi2True) == fmi2OK;
            if (!ok) break;
        }
        ok = fmi2GetReal(c, j->vr, j->n_vr, values) == fmi2OK;
        fprintf(f, "%.17g", t);
        for (size_t i = 0; i < j->n_vr; i++) fprintf(f, ",%.17g", values[i]);
        fputc('\n', f);
    }
    if (f) fclose(f);
    if (ok) ok = fmi2Terminate(c) == fmi2OK;
    fmi2FreeInstance(c);
    if (!ok) fprintf(stderr, "%s: a call failed\n", j->model);
    j->ok = ok;
    return NULL;
}

static int parse(char *arg, struct job *j, int index)
{
    char *field[7];
    int n = 0;
    for (char *p = strtok(arg, "|"); p && n < 7; p = strtok(NULL, "|")) field[n++] = p;
    if (n != 7) return 0;
    j->dir = field[0];
    j->model = field[1];
    j->guid = field[2];
    j->t_end = atof(field[3]);
    j->step = atof(field[4]);
    j->out = field[5];
    j->n_vr = 0;
    for (char *p = strtok(field[6], ","); p && j->n_vr < 512; p = strtok(NULL, ","))
        j->vr[j->n_vr++] = (fmi2ValueReference)strtoul(p, NULL, 10);
    snprintf(j->name, sizeof j->name, "%s_%d", j->model, index);
    return 1;
}

static void print_prefix(void)
{
    int (*ensure)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "PyGILState_Ensure");
    void (*release)(int) = (void (*)(int))dlsym(RTLD_DEFAULT, "PyGILState_Release");
    int (*run)(const char *) = (int (*)(const char *))dlsym(RTLD_DEFAULT, "PyRun_SimpleString");
    if (!ensure || !release || !run) {
        printf("no Python in this process\n");
        return;
    }
    int g = ensure();
    run("import sys; print('sys.prefix=' + sys.prefix, flush=True)");
    release(g);
}

int main(int argc, char **argv)
{
    int first = 1, prefix = 0;
    for (; first < argc && strncmp(argv[first], "--", 2) == 0; first++) {
        if (strcmp(argv[first], "--threads") == 0) use_barrier = 1;
        else if (strcmp(argv[first], "--print-prefix") == 0) prefix = 1;
    }
    int n = argc - first;
    if (n < 1) {
        fprintf(stderr, "usage: %s [--threads] JOB [JOB ...]\n", argv[0]);
        return 2;
    }
    struct job *jobs = calloc((size_t)n, sizeof *jobs);
    for (int i = 0; i < n; i++) {
        if (!parse(argv[first + i], &jobs[i], i)) {
            fprintf(stderr, "bad job: %s\n", argv[first + i]);
            return 2;
        }
    }
    if (use_barrier) {
        pthread_barrier_init(&barrier, NULL, (unsigned)n);
        pthread_t *th = calloc((size_t)n, sizeof *th);
        for (int i = 0; i < n; i++) pthread_create(&th[i], NULL, run, &jobs[i]);
        for (int i = 0; i < n; i++) pthread_join(th[i], NULL);
        free(th);
    } else {
        for (int i = 0; i < n; i++) run(&jobs[i]);
    }
    int ok = 1;
    for (int i = 0; i < n; i++) ok = ok && jobs[i].ok;
    free(jobs);
    fflush(stdout);
    if (prefix) print_prefix();
    printf("%s\n", ok ? "all jobs ran" : "a job failed");
    return ok ? 0 : 1;
}
