/* quadfmu's FMU loader: binaries/linux64/<model>.so of every quadfmu FMU.
 *
 * pythonfmu's binary (shipped beside this one as <model>.pythonfmu.so) needs Python's
 * symbols to be in the process already, so a host that is not a Python process could not
 * even dlopen it. This library needs nothing but libc. At fmi2Instantiate it
 *
 *   1. reuses the process's interpreter when there is one (fmpy, libcosimpy, any Python host);
 *   2. otherwise finds one: $QUADFMU_PYTHON (an executable, or a name looked up on PATH),
 *      else python3 on PATH; asks that executable (a short child process) for its version,
 *      its shared libpython, its standard library and the modules this FMU needs
 *      (resources/quadfmu_requires.txt); checks them; loads libpython RTLD_GLOBAL and starts
 *      it as that executable (so a virtual environment's packages are found), with the
 *      host's signal dispositions and no Python signal handlers left behind; releases the GIL;
 *   3. loads pythonfmu's binary and forwards every fmi2 call to it.
 *
 * fmi2Instantiate and fmi2FreeInstance are serialised process-wide, across every quadfmu FMU
 * loaded (a Python-level lock on the sys module). When no instance of this FMU is left, and
 * again at exit, it calls the wrapper's finalizePythonInterpreter (pythonfmu 0.7.0 otherwise
 * aborts some hosts at exit). The interpreter it started is never finalised: numpy cannot be
 * imported twice in one process.
 *
 * Any failure makes fmi2Instantiate log a message through the host's logger (stderr when
 * there is none) and return NULL; nothing here aborts the host.
 *
 * The design, what a host needs and how to point an FMU at an interpreter: docs/hosts.md.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <link.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "fmi2/fmi2Functions.h"

#define PY_MIN_MINOR 10 /* supported: Python 3.10 ... 3.14 */
#define PY_MAX_MINOR 14
#define PROBE_TIMEOUT_MS 60000
#define MSG 4096

extern char **environ;

/* ---------------------------------------------------------------------------------------
 * The few Python C-API functions used, looked up at run time (no Python header, no link).
 * ------------------------------------------------------------------------------------- */
typedef struct PyObjectOpaque PyObject;
typedef struct { /* PyStatus, the same layout in Python 3.8 to 3.14 */
    int type;
    const char *func;
    const char *err_msg;
    int exitcode;
} PyStatusLike;

static struct {
    int (*IsInitialized)(void);
    const char *(*GetVersion)(void);
    void (*ConfigInitPython)(void *);
    PyStatusLike (*ConfigSetBytesArgv)(void *, ssize_t, char *const *);
    PyStatusLike (*InitializeFromConfig)(const void *);
    void (*ConfigClear)(void *);
    void *(*EvalSaveThread)(void);
    int (*GILEnsure)(void);
    void (*GILRelease)(int);
    PyObject *(*ImportModule)(const char *);
    PyObject *(*GetAttrString)(PyObject *, const char *);
    int (*SetAttrString)(PyObject *, const char *, PyObject *);
    PyObject *(*CallMethod)(PyObject *, const char *, const char *, ...);
    void (*DecRef)(PyObject *);
    void (*ErrClear)(void);
    void (*ErrPrint)(void);
} py;

/* ---------------------------------------------------------------------------------------
 * The wrapper: pythonfmu's library, and its functions.
 * ------------------------------------------------------------------------------------- */
static struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
    void (*Finalize)(void); /* finalizePythonInterpreter */
} w;

static int wrapper_loaded;   /* w is filled */
static int python_ready;     /* py is filled and an interpreter runs */
static long live_instances;  /* of this FMU, changed under the process-wide Python lock */
static char self_path[PATH_MAX];

/* A process-wide mutex for the moment before any interpreter runs: every quadfmu loader in
 * the process uses the one of the first loader that was loaded (found by its symbol). */
__attribute__((visibility("default"))) pthread_mutex_t quadfmu_loader_start_lock_v1 =
    PTHREAD_MUTEX_INITIALIZER;

/* ---------------------------------------------------------------------------------------
 * Messages
 * ------------------------------------------------------------------------------------- */
static void report(const fmi2CallbackFunctions *f, fmi2String instance, const char *fmt, ...)
{
    char text[MSG];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    if (f && f->logger) {
        /* the message goes as an argument, never as a format */
        f->logger(f->componentEnvironment, instance ? instance : "", fmi2Error, "quadfmu",
                  "%s", text);
    } else {
        fprintf(stderr, "[quadfmu] %s: %s\n", instance ? instance : "", text);
    }
}

static const char HOW_TO[] =
    "To choose the interpreter, set the environment variable QUADFMU_PYTHON to a python "
    "executable (e.g. a virtual environment's bin/python; Python 3.10 to 3.14, built with a "
    "shared libpython)";

/* ---------------------------------------------------------------------------------------
 * Small helpers
 * ------------------------------------------------------------------------------------- */
/* a file that can be read, not a folder (no stat(): it needs glibc 2.33) */
static int is_file(const char *path)
{
    if (!path || !path[0]) return 0;
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0) return 0;
    char c;
    ssize_t r = read(fd, &c, 1);
    int folder = r < 0 && errno == EISDIR;
    close(fd);
    return !folder;
}

static int is_executable(const char *path)
{
    return is_file(path) && access(path, X_OK) == 0;
}

/* `name` on PATH into out (the first executable found); 0 if none */
static int on_path(const char *name, char *out, size_t n)
{
    const char *path = getenv("PATH");
    if (!path || !*path) return 0;
    const char *p = path;
    while (*p) {
        const char *end = strchr(p, ':');
        size_t len = end ? (size_t)(end - p) : strlen(p);
        if (len > 0 && len + strlen(name) + 2 < n) {
            snprintf(out, n, "%.*s/%s", (int)len, p, name);
            if (is_executable(out)) return 1;
        }
        if (!end) break;
        p = end + 1;
    }
    return 0;
}

static int hexval(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* fmuResourceLocation (file:///p, file://localhost/p, file:/p, or a plain path) into a
 * decoded path; 0 on a malformed location */
static int resource_path(const char *uri, char *out, size_t n)
{
    if (!uri) return 0;
    const char *p = uri;
    if (strncmp(p, "file://localhost/", 17) == 0) p += 16;
    else if (strncmp(p, "file:///", 8) == 0) p += 7;
    else if (strncmp(p, "file:/", 6) == 0) p += 5;
    else if (strncmp(p, "file:", 5) == 0) return 0; /* file://host/...: not this machine */
    if (*p != '/') return 0;
    size_t k = 0;
    for (; *p; p++) {
        char c = *p;
        if (c == '%') {
            int hi = hexval(p[1]), lo = hi < 0 ? -1 : hexval(p[2]);
            if (hi < 0 || lo < 0) return 0;
            c = (char)(hi * 16 + lo);
            p += 2;
            if (c == '\0') return 0;
        }
        if (k + 1 >= n) return 0;
        out[k++] = c;
    }
    while (k > 1 && out[k - 1] == '/') k--;
    out[k] = '\0';
    return 1;
}

/* ---------------------------------------------------------------------------------------
 * The process-wide start lock (before any interpreter runs)
 * ------------------------------------------------------------------------------------- */
struct names { int n; char name[256][PATH_MAX / 4]; };

static int collect(struct dl_phdr_info *info, size_t size, void *data)
{
    (void)size;
    struct names *ns = data;
    if (info->dlpi_name && info->dlpi_name[0] && ns->n < 256 &&
        strlen(info->dlpi_name) < sizeof ns->name[0]) {
        strcpy(ns->name[ns->n++], info->dlpi_name);
    }
    return 0;
}

static pthread_mutex_t *start_lock(void)
{
    static struct names ns; /* this loader's, under its guard */
    static pthread_mutex_t guard = PTHREAD_MUTEX_INITIALIZER;
    pthread_mutex_t *found = &quadfmu_loader_start_lock_v1;
    pthread_mutex_lock(&guard);
    ns.n = 0;
    dl_iterate_phdr(collect, &ns); /* in load order */
    for (int i = 0; i < ns.n; i++) {
        void *h = dlopen(ns.name[i], RTLD_NOLOAD | RTLD_LAZY | RTLD_LOCAL);
        if (!h) continue;
        void *sym = dlsym(h, "quadfmu_loader_start_lock_v1");
        dlclose(h);
        if (sym) {
            found = sym;
            break;
        }
    }
    pthread_mutex_unlock(&guard);
    return found;
}

/* ---------------------------------------------------------------------------------------
 * The interpreter
 * ------------------------------------------------------------------------------------- */
#define LOOKUP(handle, field, name)                                                        \
    do {                                                                                   \
        *(void **)(&py.field) = dlsym(handle, name);                                       \
        if (!py.field) {                                                                   \
            snprintf(err, nerr, "libpython has no symbol %s", name);                        \
            return 0;                                                                      \
        }                                                                                  \
    } while (0)

static int resolve_python(void *h, char *err, size_t nerr)
{
    LOOKUP(h, IsInitialized, "Py_IsInitialized");
    LOOKUP(h, GetVersion, "Py_GetVersion");
    LOOKUP(h, ConfigInitPython, "PyConfig_InitPythonConfig");
    LOOKUP(h, ConfigSetBytesArgv, "PyConfig_SetBytesArgv");
    LOOKUP(h, InitializeFromConfig, "Py_InitializeFromConfig");
    LOOKUP(h, ConfigClear, "PyConfig_Clear");
    LOOKUP(h, EvalSaveThread, "PyEval_SaveThread");
    LOOKUP(h, GILEnsure, "PyGILState_Ensure");
    LOOKUP(h, GILRelease, "PyGILState_Release");
    LOOKUP(h, ImportModule, "PyImport_ImportModule");
    LOOKUP(h, GetAttrString, "PyObject_GetAttrString");
    LOOKUP(h, SetAttrString, "PyObject_SetAttrString");
    LOOKUP(h, CallMethod, "PyObject_CallMethod");
    LOOKUP(h, DecRef, "Py_DecRef");
    LOOKUP(h, ErrClear, "PyErr_Clear");
    LOOKUP(h, ErrPrint, "PyErr_Print");
    return 1;
}

/* a libpython already loaded, but not in the global scope (RTLD_LOCAL): made global */
static void *loaded_libpython(void)
{
    static struct names ns;
    ns.n = 0;
    dl_iterate_phdr(collect, &ns);
    for (int i = 0; i < ns.n; i++) {
        const char *base = strrchr(ns.name[i], '/');
        base = base ? base + 1 : ns.name[i];
        if (strncmp(base, "libpython3", 10) == 0) {
            void *h = dlopen(ns.name[i], RTLD_NOLOAD | RTLD_NOW | RTLD_GLOBAL);
            if (h) return h;
        }
    }
    return NULL;
}

struct probe {
    int major, minor, shared, have_stdlib;
    char executable[PATH_MAX], library[PATH_MAX], stdlib[PATH_MAX], prefix[PATH_MAX];
    char missing[512]; /* required modules it cannot import */
    char output[1024]; /* what it printed, for messages */
};

static const char PROBE[] =
    "import importlib.util, os, sys, sysconfig\n"
    "v = sysconfig.get_config_var\n"
    "lib = ''\n"
    "for d in (v('LIBDIR'), v('LIBPL'), os.path.join(sys.base_prefix, 'lib')):\n"
    "    for n in (v('INSTSONAME'), v('LDLIBRARY')):\n"
    "        if not lib and d and n and '.so' in n and os.path.isfile(os.path.join(d, n)):\n"
    "            lib = os.path.join(d, n)\n"
    "print('quadfmu-probe version=%d.%d' % sys.version_info[:2])\n"
    "print('quadfmu-probe executable=' + sys.executable)\n"
    "print('quadfmu-probe shared=%d' % bool(v('Py_ENABLE_SHARED')))\n"
    "print('quadfmu-probe library=' + lib)\n"
    "print('quadfmu-probe stdlib=' + sysconfig.get_path('stdlib'))\n"
    "print('quadfmu-probe prefix=' + sys.prefix)\n"
    "print('quadfmu-probe missing=' + ' '.join(m for m in sys.argv[1:]\n"
    "      if importlib.util.find_spec(m) is None))\n";

static void probe_field(struct probe *pr, const char *key, const char *val)
{
    if (strcmp(key, "version") == 0) sscanf(val, "%d.%d", &pr->major, &pr->minor);
    else if (strcmp(key, "executable") == 0) snprintf(pr->executable, PATH_MAX, "%s", val);
    else if (strcmp(key, "shared") == 0) pr->shared = atoi(val);
    else if (strcmp(key, "library") == 0) snprintf(pr->library, PATH_MAX, "%s", val);
    else if (strcmp(key, "stdlib") == 0) snprintf(pr->stdlib, PATH_MAX, "%s", val);
    else if (strcmp(key, "prefix") == 0) snprintf(pr->prefix, PATH_MAX, "%s", val);
    else if (strcmp(key, "missing") == 0) snprintf(pr->missing, sizeof pr->missing, "%s", val);
}

/* Run `python -c PROBE REQUIRED...`; 1 when it answered. */
static int run_probe(const char *python, char *const *required, struct probe *pr, char *err,
                     size_t nerr)
{
    memset(pr, 0, sizeof *pr);
    int fds[2];
    if (pipe2(fds, O_CLOEXEC) != 0) {
        snprintf(err, nerr, "cannot create a pipe: %s", strerror(errno));
        return 0;
    }
    char *argv[40];
    int a = 0;
    argv[a++] = (char *)python;
    argv[a++] = "-c";
    argv[a++] = (char *)PROBE;
    for (int i = 0; required[i] && a < 39; i++) argv[a++] = required[i];
    argv[a] = NULL;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fds[1], 1);
    posix_spawn_file_actions_adddup2(&fa, fds[1], 2);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawnattr_t at;
    posix_spawnattr_init(&at);
    sigset_t none, all;
    sigemptyset(&none);
    sigfillset(&all);
    posix_spawnattr_setsigmask(&at, &none);
    posix_spawnattr_setsigdefault(&at, &all);
    posix_spawnattr_setflags(&at, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
    pid_t pid;
    int rc = posix_spawn(&pid, python, &fa, &at, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    posix_spawnattr_destroy(&at);
    close(fds[1]);
    if (rc != 0) {
        close(fds[0]);
        snprintf(err, nerr, "cannot run %s: %s", python, strerror(rc));
        return 0;
    }
    char buf[16384];
    size_t len = 0;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    int timed_out = 0;
    for (;;) {
        clock_gettime(CLOCK_MONOTONIC, &t1);
        long left = PROBE_TIMEOUT_MS - (long)((t1.tv_sec - t0.tv_sec) * 1000 +
                                              (t1.tv_nsec - t0.tv_nsec) / 1000000);
        if (left <= 0) {
            timed_out = 1;
            break;
        }
        struct pollfd pfd = {fds[0], POLLIN, 0};
        int r = poll(&pfd, 1, (int)left);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) continue;
        ssize_t got = read(fds[0], buf + len, sizeof buf - 1 - len);
        if (got < 0 && errno == EINTR) continue;
        if (got <= 0) break;
        len += (size_t)got;
        if (len >= sizeof buf - 1) break;
    }
    close(fds[0]);
    if (timed_out) kill(pid, SIGKILL);
    int status = 0;
    pid_t wr;
    do wr = waitpid(pid, &status, 0);
    while (wr < 0 && errno == EINTR);
    buf[len] = '\0';
    /* what it printed that is not ours, for messages */
    size_t o = 0;
    for (char *line = strtok(buf, "\n"); line; line = strtok(NULL, "\n")) {
        if (strncmp(line, "quadfmu-probe ", 14) == 0) {
            char *key = line + 14, *eq = strchr(key, '=');
            if (eq) {
                *eq = '\0';
                probe_field(pr, key, eq + 1);
            }
        } else if (line[0] != ' ' && o + strlen(line) + 3 < sizeof pr->output) {
            /* Python's own report: its indented details (the path configuration) left out */
            o += (size_t)snprintf(pr->output + o, sizeof pr->output - o, "%s%s", o ? " | " : "",
                                  line);
        }
    }
    if (timed_out) {
        snprintf(err, nerr, "%s did not answer within %d s", python, PROBE_TIMEOUT_MS / 1000);
        return 0;
    }
    int failed = wr == pid && !(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    if (failed || pr->major == 0) {
        const char *home = getenv("PYTHONHOME");
        char hint[PATH_MAX + 96] = "";
        if (home) snprintf(hint, sizeof hint, " (PYTHONHOME is set to '%s': unset it)", home);
        snprintf(err, nerr, "%s failed to start%s: %s", python, hint,
                 pr->output[0] ? pr->output : "no output");
        return 0;
    }
    return 1;
}

/* the modules this FMU needs (resources/quadfmu_requires.txt, one a line) */
static int read_required(const char *resources, char store[][64], char **list, int max)
{
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/quadfmu_requires.txt", resources);
    int n = 0;
    FILE *f = fopen(path, "r");
    if (f) {
        char line[128];
        while (n < max && fgets(line, sizeof line, f)) {
            line[strcspn(line, " \t\r\n#")] = '\0';
            if (!line[0]) continue;
            snprintf(store[n], 64, "%s", line);
            list[n] = store[n];
            n++;
        }
        fclose(f);
    }
    list[n] = NULL;
    return n;
}

static int host_python_running(void)
{
    int (*is_init)(void) = (int (*)(void))dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    return is_init && is_init();
}

/* An interpreter, reused or started; 1 when one runs and py is filled. */
static int ensure_python(const char *resources, char *err, size_t nerr)
{
    if (python_ready) return 1;
    if (host_python_running()) {
        if (!resolve_python(RTLD_DEFAULT, err, nerr)) return 0;
        python_ready = 1;
        return 1;
    }
    pthread_mutex_t *lock = start_lock();
    pthread_mutex_lock(lock);
    int ok = 0;
    void *h = NULL;
    char python[PATH_MAX];
    const char *from;
    struct probe pr;
    char store[32][64];
    char *required[33];

    if (host_python_running()) { /* started by another loader meanwhile */
        ok = resolve_python(RTLD_DEFAULT, err, nerr);
        goto done;
    }
    h = dlsym(RTLD_DEFAULT, "Py_IsInitialized") ? RTLD_DEFAULT : loaded_libpython();

    const char *env = getenv("QUADFMU_PYTHON");
    if (env && env[0]) {
        from = "QUADFMU_PYTHON";
        if (strchr(env, '/')) {
            snprintf(python, sizeof python, "%s", env);
            if (!is_executable(python)) {
                snprintf(err, nerr, "QUADFMU_PYTHON is '%s', which is not an executable file. %s.",
                         env, HOW_TO);
                goto done;
            }
        } else if (!on_path(env, python, sizeof python)) {
            snprintf(err, nerr, "QUADFMU_PYTHON is '%s', which is not on PATH. %s.", env, HOW_TO);
            goto done;
        }
    } else {
        from = "python3 on PATH";
        if (!on_path("python3", python, sizeof python)) {
            const char *path = getenv("PATH");
            snprintf(err, nerr,
                     "this FMU needs a Python interpreter and found none: this host runs no "
                     "Python, QUADFMU_PYTHON is not set and there is no python3 on PATH (%s). "
                     "Install Python 3.10 to 3.14 (with numpy for the plant, PositionASMC and "
                     "AttitudeMFISMC). %s.",
                     path ? path : "PATH is not set", HOW_TO);
            goto done;
        }
    }
    read_required(resources, store, required, 32);
    char why[MSG];
    if (!run_probe(python, required, &pr, why, sizeof why)) {
        snprintf(err, nerr, "the Python interpreter from %s cannot be used: %s. %s.", from, why,
                 HOW_TO);
        goto done;
    }
    if (pr.major != 3 || pr.minor < PY_MIN_MINOR || pr.minor > PY_MAX_MINOR) {
        snprintf(err, nerr,
                 "%s (from %s) is Python %d.%d; quadfmu FMUs need Python 3.%d to 3.%d. %s.",
                 pr.executable, from, pr.major, pr.minor, PY_MIN_MINOR, PY_MAX_MINOR, HOW_TO);
        goto done;
    }
    if (!pr.library[0]) {
        snprintf(err, nerr,
                 "%s (from %s, Python %d.%d) has no shared libpython (it was built without "
                 "--enable-shared%s), which a host that is not a Python process needs. %s.",
                 pr.executable, from, pr.major, pr.minor,
                 pr.shared ? ", or its library is missing" : "", HOW_TO);
        goto done;
    }
    char os_py[PATH_MAX + 8];
    snprintf(os_py, sizeof os_py, "%s/os.py", pr.stdlib);
    if (!is_file(os_py)) {
        snprintf(err, nerr, "the standard library of %s is not at %s. %s.", pr.executable,
                 pr.stdlib, HOW_TO);
        goto done;
    }
    if (pr.missing[0]) {
        snprintf(err, nerr,
                 "this FMU needs the Python module(s) %s, which %s (from %s, prefix %s) cannot "
                 "import: install them there (%s -m pip install %s), or choose another "
                 "interpreter. %s.",
                 pr.missing, pr.executable, from, pr.prefix, pr.executable, pr.missing, HOW_TO);
        goto done;
    }
    if (h == NULL) {
        h = dlopen(pr.library, RTLD_NOW | RTLD_GLOBAL);
        if (!h) {
            const char *e = dlerror();
            snprintf(err, nerr, "cannot load %s: %s. %s.", pr.library, e ? e : "?", HOW_TO);
            goto done;
        }
    }
    if (!resolve_python(h, err, nerr)) goto done;
    char want[16];
    snprintf(want, sizeof want, "%d.%d.", pr.major, pr.minor);
    if (strncmp(py.GetVersion(), want, strlen(want)) != 0) {
        snprintf(err, nerr,
                 "this process has already loaded libpython %.16s, but %s is Python %d.%d: "
                 "point QUADFMU_PYTHON at a Python %.5s",
                 py.GetVersion(), pr.executable, pr.major, pr.minor, py.GetVersion());
        goto done;
    }

    /* start it as that executable; keep the host's signal dispositions */
    static const int sigs[] = {SIGINT, SIGPIPE, SIGXFSZ, SIGTERM, SIGHUP, SIGQUIT};
    struct sigaction saved[6];
    for (int i = 0; i < 6; i++) sigaction(sigs[i], NULL, &saved[i]);
    static _Alignas(64) unsigned char config[16384];
    memset(config, 0, sizeof config);
    py.ConfigInitPython(config);
    char *argv[2] = {pr.executable, NULL};
    PyStatusLike st = py.ConfigSetBytesArgv(config, 1, argv);
    if (st.type == 0) st = py.InitializeFromConfig(config);
    py.ConfigClear(config);
    for (int i = 0; i < 6; i++) sigaction(sigs[i], &saved[i], NULL);
    if (st.type != 0) {
        snprintf(err, nerr, "Python %s (%s) failed to start: %s%s%s. %s.", pr.executable,
                 pr.library, st.func ? st.func : "", st.func ? ": " : "",
                 st.err_msg ? st.err_msg : "exit", HOW_TO);
        goto done;
    }
    py.EvalSaveThread(); /* the GIL goes to whoever calls next */
    ok = 1;
done:
    if (ok) python_ready = 1;
    pthread_mutex_unlock(lock);
    return ok;
}

/* The process-wide lock of instantiation and freeing: a lock object on the sys module, shared
 * by every quadfmu FMU in the process; taken with the GIL, which it releases while it waits. */
static int py_lock(int acquire)
{
    int g = py.GILEnsure();
    int ok = 0;
    PyObject *thread = py.ImportModule("_thread");
    PyObject *sys = py.ImportModule("sys");
    if (thread && sys) {
        PyObject *lock = py.GetAttrString(sys, "_quadfmu_instantiate_lock");
        if (!lock) {
            py.ErrClear(); /* no Python code runs between here and the set: atomic under the GIL */
            lock = py.CallMethod(thread, "allocate_lock", NULL);
            if (lock && py.SetAttrString(sys, "_quadfmu_instantiate_lock", lock) != 0) {
                py.DecRef(lock);
                lock = NULL;
            }
        }
        if (lock) {
            PyObject *r = py.CallMethod(lock, acquire ? "acquire" : "release", NULL);
            if (r) {
                ok = 1;
                py.DecRef(r);
            }
            py.DecRef(lock);
        }
    }
    if (!ok) py.ErrClear();
    if (thread) py.DecRef(thread);
    if (sys) py.DecRef(sys);
    py.GILRelease(g);
    return ok;
}

/* ---------------------------------------------------------------------------------------
 * The wrapper
 * ------------------------------------------------------------------------------------- */
static void release_at_exit(void)
{
    if (wrapper_loaded && w.Finalize) w.Finalize();
}

#define WRAP(field, name)                                                                  \
    do {                                                                                   \
        *(void **)(&w.field) = dlsym(h, name);                                             \
        if (!w.field) {                                                                    \
            snprintf(err, nerr, "%s has no function %s", path, name);                       \
            return 0;                                                                      \
        }                                                                                  \
    } while (0)

static int load_wrapper(char *err, size_t nerr)
{
    if (wrapper_loaded) return 1;
    char path[PATH_MAX + 16];
    size_t n = strlen(self_path);
    if (n < 3 || strcmp(self_path + n - 3, ".so") != 0) {
        snprintf(err, nerr, "cannot tell this library's own path (%s)", self_path);
        return 0;
    }
    snprintf(path, sizeof path, "%.*s.pythonfmu.so", (int)(n - 3), self_path);
    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        const char *e = dlerror();
        snprintf(err, nerr, "cannot load pythonfmu's library %s: %s", path, e ? e : "?");
        return 0;
    }
    WRAP(Instantiate, "fmi2Instantiate");
    WRAP(FreeInstance, "fmi2FreeInstance");
    WRAP(SetDebugLogging, "fmi2SetDebugLogging");
    WRAP(SetupExperiment, "fmi2SetupExperiment");
    WRAP(EnterInitializationMode, "fmi2EnterInitializationMode");
    WRAP(ExitInitializationMode, "fmi2ExitInitializationMode");
    WRAP(Terminate, "fmi2Terminate");
    WRAP(Reset, "fmi2Reset");
    WRAP(GetReal, "fmi2GetReal");
    WRAP(GetInteger, "fmi2GetInteger");
    WRAP(GetBoolean, "fmi2GetBoolean");
    WRAP(GetString, "fmi2GetString");
    WRAP(SetReal, "fmi2SetReal");
    WRAP(SetInteger, "fmi2SetInteger");
    WRAP(SetBoolean, "fmi2SetBoolean");
    WRAP(SetString, "fmi2SetString");
    WRAP(GetFMUstate, "fmi2GetFMUstate");
    WRAP(SetFMUstate, "fmi2SetFMUstate");
    WRAP(FreeFMUstate, "fmi2FreeFMUstate");
    WRAP(SerializedFMUstateSize, "fmi2SerializedFMUstateSize");
    WRAP(SerializeFMUstate, "fmi2SerializeFMUstate");
    WRAP(DeSerializeFMUstate, "fmi2DeSerializeFMUstate");
    WRAP(GetDirectionalDerivative, "fmi2GetDirectionalDerivative");
    WRAP(SetRealInputDerivatives, "fmi2SetRealInputDerivatives");
    WRAP(GetRealOutputDerivatives, "fmi2GetRealOutputDerivatives");
    WRAP(DoStep, "fmi2DoStep");
    WRAP(CancelStep, "fmi2CancelStep");
    WRAP(GetStatus, "fmi2GetStatus");
    WRAP(GetRealStatus, "fmi2GetRealStatus");
    WRAP(GetIntegerStatus, "fmi2GetIntegerStatus");
    WRAP(GetBooleanStatus, "fmi2GetBooleanStatus");
    WRAP(GetStringStatus, "fmi2GetStringStatus");
    WRAP(Finalize, "finalizePythonInterpreter");
    wrapper_loaded = 1;
    /* runs before the wrapper's own C++ static destructors (registered when it loaded) */
    atexit(release_at_exit);
    return 1;
}

__attribute__((constructor)) static void on_load(void)
{
    Dl_info info;
    if (dladdr((void *)&on_load, &info) && info.dli_fname) {
        snprintf(self_path, sizeof self_path, "%s", info.dli_fname);
        /* never unloaded: its start lock, its exit hook and the wrapper must outlive every
         * use (pythonfmu's library cannot be unloaded anyway) */
        dlopen(self_path, RTLD_NOLOAD | RTLD_NODELETE | RTLD_NOW);
    }
}

/* ---------------------------------------------------------------------------------------
 * FMI 2.0
 * ------------------------------------------------------------------------------------- */
#define EXPORT __attribute__((visibility("default")))

EXPORT const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
EXPORT const char *fmi2GetVersion(void) { return fmi2Version; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                     fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char err[MSG] = "";
    char resources[PATH_MAX];
    const char *base = strrchr(self_path, '/');
    char model[256];
    snprintf(model, sizeof model, "%s", base ? base + 1 : "this FMU");
    char *dot = strrchr(model, '.');
    if (dot) *dot = '\0';
    if (!resource_path(fmuResourceLocation, resources, sizeof resources)) {
        report(functions, instanceName,
               "%s: fmuResourceLocation '%s' is not a file URI of this machine's file system",
               model, fmuResourceLocation ? fmuResourceLocation : "(null)");
        return NULL;
    }
    if (strstr(resources, "%20")) { /* pythonfmu would read it as a space */
        report(functions, instanceName,
               "%s: the FMU's folder %s holds the characters %%20, which pythonfmu cannot "
               "read: extract it elsewhere", model, resources);
        return NULL;
    }
    if (!ensure_python(resources, err, sizeof err) || !load_wrapper(err, sizeof err)) {
        report(functions, instanceName, "%s: %s", model, err);
        return NULL;
    }
    char uri[PATH_MAX + 8];
    snprintf(uri, sizeof uri, "file://%s", resources);
    if (!py_lock(1)) {
        report(functions, instanceName, "%s: cannot take the instantiation lock", model);
        return NULL;
    }
    fmi2Component c = w.Instantiate(instanceName, fmuType, fmuGUID, uri, functions, visible,
                                    loggingOn);
    if (c) live_instances++;
    py_lock(0);
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    if (!c || !wrapper_loaded) return;
    int locked = py_lock(1);
    w.FreeInstance(c);
    if (--live_instances <= 0) {
        live_instances = 0;
        w.Finalize(); /* a later instance makes a new state */
    }
    if (locked) py_lock(0);
}

/* pythonfmu's clean-up, for hosts that call it (orchestrator.cosim does, at exit) */
EXPORT void finalizePythonInterpreter(void)
{
    if (wrapper_loaded) w.Finalize();
}

#define FORWARD(ret, name, field, params, args)                                             \
    EXPORT ret name params                                                                 \
    {                                                                                      \
        if (!wrapper_loaded) return fmi2Error;                                             \
        return w.field args;                                                               \
    }

FORWARD(fmi2Status, fmi2SetDebugLogging, SetDebugLogging,
        (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), (c, on, n, cat))
FORWARD(fmi2Status, fmi2SetupExperiment, SetupExperiment,
        (fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd, fmi2Real t1),
        (c, td, tol, t0, sd, t1))
FORWARD(fmi2Status, fmi2EnterInitializationMode, EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Status, fmi2ExitInitializationMode, ExitInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Status, fmi2Terminate, Terminate, (fmi2Component c), (c))
FORWARD(fmi2Status, fmi2Reset, Reset, (fmi2Component c), (c))
FORWARD(fmi2Status, fmi2GetReal, GetReal,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2GetInteger, GetInteger,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2GetBoolean, GetBoolean,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2GetString, GetString,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), (c, vr, n, v))
FORWARD(fmi2Status, fmi2SetReal, SetReal,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]),
        (c, vr, n, v))
FORWARD(fmi2Status, fmi2SetInteger, SetInteger,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]),
        (c, vr, n, v))
FORWARD(fmi2Status, fmi2SetBoolean, SetBoolean,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]),
        (c, vr, n, v))
FORWARD(fmi2Status, fmi2SetString, SetString,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]),
        (c, vr, n, v))
FORWARD(fmi2Status, fmi2GetFMUstate, GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2Status, fmi2SetFMUstate, SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FORWARD(fmi2Status, fmi2FreeFMUstate, FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2Status, fmi2SerializedFMUstateSize, SerializedFMUstateSize,
        (fmi2Component c, fmi2FMUstate s, size_t *n), (c, s, n))
FORWARD(fmi2Status, fmi2SerializeFMUstate, SerializeFMUstate,
        (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n), (c, s, b, n))
FORWARD(fmi2Status, fmi2DeSerializeFMUstate, DeSerializeFMUstate,
        (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s), (c, b, n, s))
FORWARD(fmi2Status, fmi2GetDirectionalDerivative, GetDirectionalDerivative,
        (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
         size_t nz, const fmi2Real dv[], fmi2Real dz[]),
        (c, u, nu, z, nz, dv, dz))
FORWARD(fmi2Status, fmi2SetRealInputDerivatives, SetRealInputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[],
         const fmi2Real v[]),
        (c, vr, n, o, v))
FORWARD(fmi2Status, fmi2GetRealOutputDerivatives, GetRealOutputDerivatives,
        (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[],
         fmi2Real v[]),
        (c, vr, n, o, v))
FORWARD(fmi2Status, fmi2DoStep, DoStep,
        (fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior), (c, t, h, noSetPrior))
FORWARD(fmi2Status, fmi2CancelStep, CancelStep, (fmi2Component c), (c))
FORWARD(fmi2Status, fmi2GetStatus, GetStatus,
        (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v))
FORWARD(fmi2Status, fmi2GetRealStatus, GetRealStatus,
        (fmi2Component c, const fmi2StatusKind k, fmi2Real *v), (c, k, v))
FORWARD(fmi2Status, fmi2GetIntegerStatus, GetIntegerStatus,
        (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v))
FORWARD(fmi2Status, fmi2GetBooleanStatus, GetBooleanStatus,
        (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v), (c, k, v))
FORWARD(fmi2Status, fmi2GetStringStatus, GetStringStatus,
        (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))
