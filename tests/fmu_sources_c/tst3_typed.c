/* Test FMU (FMI 3.0 co-simulation, C): the numeric types pythonfmu3 cannot make.
 *
 *   inputs  u (Float64), f (Float32), i8 (Int8), w (UInt16), b (Boolean)
 *   outputs x (Float64) = integral of k u,  f2 (Float32) = 2 f,  i8p (Int8) = i8 + 1,
 *           w2 (UInt16) = 2 w,  steps (Int64) = steps taken,  nb (Boolean) = not b
 *   parameters k (Float64), t_end (Float64): at t_end the FMU asks to end the simulation
 *
 * Only the functions the tests call are real; fmpy binds every fmi3* symbol, so the others
 * are generated stubs (tst3_stubs.c, by the test) that return fmi3Error. No FMI header is
 * included: the types below are the FMI 3.0 ones (fmi3PlatformTypes.h) by ABI.
 */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

typedef void (*LogFn)(void *env, int status, const char *category, const char *message);

enum { VR_U = 1, VR_F, VR_I8, VR_W, VR_B, VR_X, VR_F2, VR_I8P, VR_W2, VR_STEPS, VR_NB, VR_K, VR_T_END };

typedef struct {
    double u, x, k, t_end;
    float f;
    int8_t i8;
    uint16_t w;
    bool b;
    int64_t steps;
} Model;

void *fmi3InstantiateCoSimulation(const char *name, const char *token, const char *res,
                                  bool visible, bool logging, bool eventMode, bool earlyReturn,
                                  const unsigned int *req, size_t nreq, void *env, LogFn log,
                                  void *update) {
    Model *m = calloc(1, sizeof(Model));
    m->k = 1.0;
    m->t_end = 1e300;
    return m;
}
void fmi3FreeInstance(void *c) { free(c); }
int fmi3EnterInitializationMode(void *c, bool tolDef, double tol, double t0, bool stopDef, double stop) { return 0; }
int fmi3ExitInitializationMode(void *c) { return 0; }
int fmi3Terminate(void *c) { return 0; }

int fmi3DoStep(void *c, double t, double h, bool noPrior, bool *event, bool *terminate,
               bool *early, double *last) {
    Model *m = c;
    double h_done = h;
    *event = false; *terminate = false; *early = false;
    if (t + h >= m->t_end) {  /* ask to end the run at t_end (it integrates up to there) */
        h_done = m->t_end - t;
        *terminate = true;
    }
    m->x += h_done * m->k * m->u;
    m->steps += 1;
    *last = t + h_done;
    return 0;
}

int fmi3GetFloat64(void *c, const unsigned int vr[], size_t n, double v[], size_t nv) {
    Model *m = c;
    if (n != nv) return 3;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_U: v[i] = m->u; break;
        case VR_X: v[i] = m->x; break;
        case VR_K: v[i] = m->k; break;
        case VR_T_END: v[i] = m->t_end; break;
        default: return 3;
        }
    }
    return 0;
}
int fmi3SetFloat64(void *c, const unsigned int vr[], size_t n, const double v[], size_t nv) {
    Model *m = c;
    if (n != nv) return 3;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_U) m->u = v[i];
        else if (vr[i] == VR_K) m->k = v[i];
        else if (vr[i] == VR_T_END) m->t_end = v[i];
        else return 3;
    }
    return 0;
}
int fmi3GetFloat32(void *c, const unsigned int vr[], size_t n, float v[], size_t nv) {
    Model *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_F) v[i] = m->f;
        else if (vr[i] == VR_F2) v[i] = 2.0f * m->f;
        else return 3;
    }
    return 0;
}
int fmi3SetFloat32(void *c, const unsigned int vr[], size_t n, const float v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_F) return 3; ((Model *)c)->f = v[i]; }
    return 0;
}
int fmi3GetInt8(void *c, const unsigned int vr[], size_t n, int8_t v[], size_t nv) {
    Model *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_I8) v[i] = m->i8;
        else if (vr[i] == VR_I8P) v[i] = (int8_t)(m->i8 + 1);
        else return 3;
    }
    return 0;
}
int fmi3SetInt8(void *c, const unsigned int vr[], size_t n, const int8_t v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_I8) return 3; ((Model *)c)->i8 = v[i]; }
    return 0;
}
int fmi3GetUInt16(void *c, const unsigned int vr[], size_t n, uint16_t v[], size_t nv) {
    Model *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_W) v[i] = m->w;
        else if (vr[i] == VR_W2) v[i] = (uint16_t)(2 * m->w);
        else return 3;
    }
    return 0;
}
int fmi3SetUInt16(void *c, const unsigned int vr[], size_t n, const uint16_t v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_W) return 3; ((Model *)c)->w = v[i]; }
    return 0;
}
int fmi3GetInt64(void *c, const unsigned int vr[], size_t n, int64_t v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_STEPS) return 3; v[i] = ((Model *)c)->steps; }
    return 0;
}
int fmi3GetBoolean(void *c, const unsigned int vr[], size_t n, bool v[], size_t nv) {
    Model *m = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == VR_B) v[i] = m->b;
        else if (vr[i] == VR_NB) v[i] = !m->b;
        else return 3;
    }
    return 0;
}
int fmi3SetBoolean(void *c, const unsigned int vr[], size_t n, const bool v[], size_t nv) {
    for (size_t i = 0; i < n; i++) { if (vr[i] != VR_B) return 3; ((Model *)c)->b = v[i]; }
    return 0;
}
