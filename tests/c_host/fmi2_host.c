/* A plain C FMI 2.0 co-simulation host (no Python, no preloading): the test suite compiles it with the
 * system C compiler against the FMI 2.0 headers that fmpy ships (fmpy/c-code) and runs our FMUs in it.
 *
 * It reads a plan (written by tests/test_exchange.py from the exported SSD) from the file argv[1]:
 *
 *   fmu <unzip dir> <model identifier> <guid> <instance name>
 *   real|int <fmu index> <value reference> <value>          start value of a parameter
 *   string <fmu index> <value reference> <value to the end of the line>
 *   conn real|int <source fmu> <source vr> <target fmu> <target vr>
 *   record real|int <fmu index> <value reference>
 *   logging 0|1                                              loggingOn of fmi2Instantiate (default 0)
 *   run <start time> <step size> <number of steps> <record every n steps> <stop time>
 *
 * and runs the master algorithm of bogie.cosim.master (Jacobi, t_n = t0 + n h, the initial outputs passed
 * on after each FMU leaves initialisation in the plan's order), writing the recorded values with 17
 * significant digits to argv[2]. It terminates and frees every instance, unloads nothing it cannot, and
 * returns 0 only when every call succeeded. Messages of the FMUs go to stderr.
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_FMUS 8
#define MAX_ITEMS 4096

typedef struct {
    void *lib;
    fmi2Component c;
    char dir[4096], id[256], guid[256], name[256];
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInit;
    fmi2ExitInitializationModeTYPE *exitInit;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2GetIntegerTYPE *getInteger;
    fmi2SetStringTYPE *setString;
    fmi2DoStepTYPE *doStep;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *freeInstance;
} Fmu;

typedef struct { int is_int, src, dst; fmi2ValueReference src_vr, dst_vr; double r; int i; } Conn;
typedef struct { int kind, fmu; fmi2ValueReference vr; double r; int i; char s[8192]; } Start;
typedef struct { int is_int, fmu; fmi2ValueReference vr; } Rec;

static Fmu fmus[MAX_FMUS];
static int n_fmus;
static Conn conns[MAX_ITEMS];
static int n_conns;
static Start starts[256];
static int n_starts;
static Rec recs[MAX_ITEMS];
static int n_recs;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    fprintf(stderr, "[%s status %d %s] %s\n", instance ? instance : "?", (int)status, category ? category : "",
            message ? message : "");
}

static int fail(const char *what, const char *who) {
    fprintf(stderr, "host: %s failed (%s)\n", what, who);
    return 1;
}

static void *sym(Fmu *f, const char *name) {
    void *p = dlsym(f->lib, name);
    if (!p) fprintf(stderr, "host: %s has no symbol %s\n", f->id, name);
    return p;
}

static int load(Fmu *f) {
    char path[8192];
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", f->dir, f->id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL); /* as FMI Library and most tools do: no RTLD_GLOBAL */
    if (!f->lib) {
        fprintf(stderr, "host: dlopen(%s): %s\n", path, dlerror());
        return 1;
    }
    f->instantiate = (fmi2InstantiateTYPE *)sym(f, "fmi2Instantiate");
    f->setupExperiment = (fmi2SetupExperimentTYPE *)sym(f, "fmi2SetupExperiment");
    f->enterInit = (fmi2EnterInitializationModeTYPE *)sym(f, "fmi2EnterInitializationMode");
    f->exitInit = (fmi2ExitInitializationModeTYPE *)sym(f, "fmi2ExitInitializationMode");
    f->setReal = (fmi2SetRealTYPE *)sym(f, "fmi2SetReal");
    f->getReal = (fmi2GetRealTYPE *)sym(f, "fmi2GetReal");
    f->setInteger = (fmi2SetIntegerTYPE *)sym(f, "fmi2SetInteger");
    f->getInteger = (fmi2GetIntegerTYPE *)sym(f, "fmi2GetInteger");
    f->setString = (fmi2SetStringTYPE *)sym(f, "fmi2SetString");
    f->doStep = (fmi2DoStepTYPE *)sym(f, "fmi2DoStep");
    f->terminate = (fmi2TerminateTYPE *)sym(f, "fmi2Terminate");
    f->freeInstance = (fmi2FreeInstanceTYPE *)sym(f, "fmi2FreeInstance");
    return !(f->instantiate && f->setupExperiment && f->enterInit && f->exitInit && f->setReal && f->getReal &&
             f->setInteger && f->getInteger && f->setString && f->doStep && f->terminate && f->freeInstance);
}

static int get_outputs(int k) {
    for (int j = 0; j < n_conns; j++) {
        Conn *c = &conns[j];
        if (c->src != k) continue;
        fmi2Status s = c->is_int ? fmus[k].getInteger(fmus[k].c, &c->src_vr, 1, &c->i)
                                 : fmus[k].getReal(fmus[k].c, &c->src_vr, 1, &c->r);
        if (s > fmi2Warning) return fail("fmi2Get", fmus[k].name);
    }
    return 0;
}

static int set_inputs(int k) {
    for (int j = 0; j < n_conns; j++) {
        Conn *c = &conns[j];
        if (c->dst != k) continue;
        fmi2Status s = c->is_int ? fmus[k].setInteger(fmus[k].c, &c->dst_vr, 1, &c->i)
                                 : fmus[k].setReal(fmus[k].c, &c->dst_vr, 1, &c->r);
        if (s > fmi2Warning) return fail("fmi2Set", fmus[k].name);
    }
    return 0;
}

static void record(FILE *out, double t) {
    fprintf(out, "%.17g", t);
    for (int j = 0; j < n_recs; j++) {
        Fmu *f = &fmus[recs[j].fmu];
        if (recs[j].is_int) {
            fmi2Integer v = 0;
            f->getInteger(f->c, &recs[j].vr, 1, &v);
            fprintf(out, ",%d", (int)v);
        } else {
            fmi2Real v = 0;
            f->getReal(f->c, &recs[j].vr, 1, &v);
            fprintf(out, ",%.17g", v);
        }
    }
    fprintf(out, "\n");
}

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s PLAN RESULTS\n", argv[0]);
        return 2;
    }
    FILE *plan = fopen(argv[1], "r");
    if (!plan) return fail("opening the plan", argv[1]);
    char line[16384], kind[32], type[16];
    double t0 = 0, h = 0, t_stop = 0;
    long n_steps = 0, every = 1;
    int logging = 0;
    while (fgets(line, sizeof line, plan)) {
        line[strcspn(line, "\n")] = 0;
        if (sscanf(line, "%31s", kind) != 1) continue;
        if (!strcmp(kind, "fmu")) {
            Fmu *f = &fmus[n_fmus++];
            if (sscanf(line, "fmu %4095s %255s %255s %255s", f->dir, f->id, f->guid, f->name) != 4)
                return fail("reading", line);
        } else if (!strcmp(kind, "real") || !strcmp(kind, "int")) {
            Start *s = &starts[n_starts++];
            s->kind = kind[0];
            if (sscanf(line, "%*s %d %u %lf", &s->fmu, &s->vr, &s->r) != 3) return fail("reading", line);
            s->i = (int)s->r;
        } else if (!strcmp(kind, "string")) {
            Start *s = &starts[n_starts++];
            int used = 0;
            s->kind = 's';
            if (sscanf(line, "string %d %u %n", &s->fmu, &s->vr, &used) != 2) return fail("reading", line);
            snprintf(s->s, sizeof s->s, "%s", line + used);
        } else if (!strcmp(kind, "conn")) {
            Conn *c = &conns[n_conns++];
            if (sscanf(line, "conn %15s %d %u %d %u", type, &c->src, &c->src_vr, &c->dst, &c->dst_vr) != 5)
                return fail("reading", line);
            c->is_int = !strcmp(type, "int");
        } else if (!strcmp(kind, "record")) {
            Rec *r = &recs[n_recs++];
            if (sscanf(line, "record %15s %d %u", type, &r->fmu, &r->vr) != 3) return fail("reading", line);
            r->is_int = !strcmp(type, "int");
        } else if (!strcmp(kind, "logging")) {
            if (sscanf(line, "logging %d", &logging) != 1) return fail("reading", line);
        } else if (!strcmp(kind, "run")) {
            if (sscanf(line, "run %lf %lf %ld %ld %lf", &t0, &h, &n_steps, &every, &t_stop) != 5)
                return fail("reading", line);
        }
    }
    fclose(plan);
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    int rc = 0;
    for (int k = 0; k < n_fmus && !rc; k++) {
        Fmu *f = &fmus[k];
        char uri[8192];
        if (load(f)) return fail("loading", f->id);
        snprintf(uri, sizeof uri, "file://%s/resources", f->dir);
        f->c = f->instantiate(f->name, fmi2CoSimulation, f->guid, uri, &callbacks, fmi2False, logging ? fmi2True : fmi2False);
        if (!f->c) return fail("fmi2Instantiate", f->name);
        if (f->setupExperiment(f->c, fmi2False, 0.0, t0, fmi2True, t_stop) > fmi2Warning) rc = fail("setup", f->name);
    }
    for (int j = 0; j < n_starts && !rc; j++) {
        Start *s = &starts[j];
        Fmu *f = &fmus[s->fmu];
        fmi2String str = s->s;
        fmi2Status st = s->kind == 'r' ? f->setReal(f->c, &s->vr, 1, &s->r)
                      : s->kind == 'i' ? f->setInteger(f->c, &s->vr, 1, &s->i)
                                       : f->setString(f->c, &s->vr, 1, &str);
        if (st > fmi2Warning) rc = fail("setting a start value", f->name);
    }
    for (int k = 0; k < n_fmus && !rc; k++)
        if (fmus[k].enterInit(fmus[k].c) > fmi2Warning) rc = fail("fmi2EnterInitializationMode", fmus[k].name);
    for (int k = 0; k < n_fmus && !rc; k++) rc = get_outputs(k); /* provisional values of everyone */
    for (int k = 0; k < n_fmus && !rc; k++) rc = set_inputs(k);
    for (int k = 0; k < n_fmus && !rc; k++) {
        if (fmus[k].exitInit(fmus[k].c) > fmi2Warning) rc = fail("fmi2ExitInitializationMode", fmus[k].name);
        if (!rc) rc = get_outputs(k);
        for (int m = k + 1; m < n_fmus && !rc; m++) rc = set_inputs(m);
    }
    FILE *out = rc ? NULL : fopen(argv[2], "w");
    if (!rc && !out) rc = fail("opening the results", argv[2]);
    if (!rc) record(out, t0);
    for (long n = 0; n < n_steps && !rc; n++) {
        double t = t0 + n * h;
        for (int k = 0; k < n_fmus && !rc; k++) rc = set_inputs(k);
        for (int k = 0; k < n_fmus && !rc; k++)
            if (fmus[k].doStep(fmus[k].c, t, h, fmi2True) > fmi2Warning) rc = fail("fmi2DoStep", fmus[k].name);
        for (int k = 0; k < n_fmus && !rc; k++) rc = get_outputs(k);
        if (!rc && ((n + 1) % every == 0 || n + 1 == n_steps)) record(out, t0 + (n + 1) * h);
    }
    if (out) fclose(out);
    for (int k = 0; k < n_fmus; k++) {
        if (!fmus[k].c) continue;
        if (fmus[k].terminate(fmus[k].c) > fmi2Warning) rc = fail("fmi2Terminate", fmus[k].name);
        fmus[k].freeInstance(fmus[k].c);
        fmus[k].c = NULL;
    }
    /* no dlclose: pythonfmu libraries stay loaded until exit (their GNU-unique symbols make it a no-op) */
    fprintf(stderr, "host: %s\n", rc ? "failed" : "done");
    return rc;
}
