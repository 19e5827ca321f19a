/* CasADi SX instruction lists run on many points at once (C99, exact IEEE arithmetic).
 *
 * codesign_nlp/nlp/batched_sx.py reads a function's instruction list once
 * (operation code, arguments, result, constant; its KERNEL_OPERATIONS table
 * maps CasADi's operations to the codes below) and calls codesign_sx_run with
 * every work register a row of `points` values. Compiled without fast-math
 * and without contraction, so that each point gets the numbers of CasADi's
 * own virtual machine to the last bit.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>

/* the instruction's argument and result registers: rows of work (T values each) */
#define x (work + ia)
#define y (work + ib)
#define z (work + io)

void codesign_sx_run(int64_t n_instructions, const int64_t *code, const int64_t *a, const int64_t *b,
                     const int64_t *out, const double *constant, int64_t points, const double *inputs,
                     double *outputs, double *work)
{
    for (int64_t k = 0; k < n_instructions; ++k) {
        const int64_t c = code[k];
        const int64_t ia = a[k] * points, ib = b[k] * points, io = out[k] * points;
        int64_t t;
        switch (c) {
        case 0: for (t = 0; t < points; ++t) z[t] = x[t]; break;
        case 1: for (t = 0; t < points; ++t) z[t] = x[t] + y[t]; break;
        case 2: for (t = 0; t < points; ++t) z[t] = x[t] - y[t]; break;
        case 3: for (t = 0; t < points; ++t) z[t] = x[t] * y[t]; break;
        case 4: for (t = 0; t < points; ++t) z[t] = x[t] / y[t]; break;
        case 5: for (t = 0; t < points; ++t) z[t] = -x[t]; break;
        case 6: for (t = 0; t < points; ++t) z[t] = sqrt(x[t]); break;
        case 7: for (t = 0; t < points; ++t) z[t] = x[t] * x[t]; break;
        case 8: for (t = 0; t < points; ++t) z[t] = 2.0 * x[t]; break;
        case 9: for (t = 0; t < points; ++t) z[t] = sin(x[t]); break;
        case 10: for (t = 0; t < points; ++t) z[t] = cos(x[t]); break;
        case 11: for (t = 0; t < points; ++t) z[t] = 1.0 / x[t]; break;
        case 12: for (t = 0; t < points; ++t) z[t] = x[t] != 0.0 ? y[t] : 0.0; break;
        case 13: for (t = 0; t < points; ++t) z[t] = x[t] < y[t] ? 1.0 : 0.0; break;
        case 14: for (t = 0; t < points; ++t) z[t] = x[t] <= y[t] ? 1.0 : 0.0; break;
        case 15: for (t = 0; t < points; ++t) z[t] = x[t] == 0.0 ? 1.0 : 0.0; break;
        case 16: { const double v = constant[k]; for (t = 0; t < points; ++t) z[t] = v; } break;
        case 17: for (t = 0; t < points; ++t) z[t] = inputs[ia + t]; break;
        case 18: for (t = 0; t < points; ++t) outputs[io + t] = x[t]; break;
        case 19: for (t = 0; t < points; ++t) z[t] = x[t] == y[t] ? 1.0 : 0.0; break;
        case 20: for (t = 0; t < points; ++t) z[t] = x[t] != y[t] ? 1.0 : 0.0; break;
        case 21: for (t = 0; t < points; ++t) z[t] = (x[t] != 0.0 && y[t] != 0.0) ? 1.0 : 0.0; break;
        case 22: for (t = 0; t < points; ++t) z[t] = (x[t] != 0.0 || y[t] != 0.0) ? 1.0 : 0.0; break;
        case 23: for (t = 0; t < points; ++t) z[t] = fabs(x[t]); break;
        case 24: for (t = 0; t < points; ++t) z[t] = exp(x[t]); break;
        case 25: for (t = 0; t < points; ++t) z[t] = log(x[t]); break;
        case 26: for (t = 0; t < points; ++t) z[t] = tan(x[t]); break;
        case 27: for (t = 0; t < points; ++t) z[t] = atan2(x[t], y[t]); break;
        case 28: for (t = 0; t < points; ++t) z[t] = fmin(x[t], y[t]); break;
        case 29: for (t = 0; t < points; ++t) z[t] = fmax(x[t], y[t]); break;
        case 30: for (t = 0; t < points; ++t) z[t] = pow(x[t], y[t]); break;
        case 31: for (t = 0; t < points; ++t) z[t] = acos(x[t]); break;
        case 32: for (t = 0; t < points; ++t) z[t] = asin(x[t]); break;
        case 33: for (t = 0; t < points; ++t) z[t] = atan(x[t]); break;
        default: for (t = 0; t < points; ++t) z[t] = tanh(x[t]); break;
        }
    }
}
