/* The upper triangle of J^T J summed in a precomputed order (C99, exact IEEE arithmetic).
 *
 * codesign_nlp/solvers/gram.py finds, once, every product of the upper
 * triangle of J^T J and the order SciPy's csr_matmat adds them in; this loop
 * adds them (out[targets[p]] += row[first[p]] * row[second[p]] for every row
 * of every group, rows ascending). Compiled without fast-math and without
 * contraction: the values equal scipy.sparse.triu(J.T @ J)'s to the last bit.
 */
#include <stdint.h>
#include <stdlib.h>

int codesign_gram_accumulate(const double *data, const int64_t *positions, int64_t n_groups,
                             const int64_t *group_rows, const int64_t *row_offsets, const int64_t *widths,
                             const int64_t *pair_offsets, const int32_t *first, const int32_t *second,
                             const int32_t *targets, double *out)
{
    int64_t largest = 1;
    for (int64_t g = 0; g < n_groups; ++g)
        if (widths[g] > largest)
            largest = widths[g];
    double *row = (double *)malloc((size_t)largest * sizeof(double));
    if (!row)
        return -1;
    for (int64_t g = 0; g < n_groups; ++g)
        for (int64_t r = group_rows[g]; r < group_rows[g + 1]; ++r) {
            const int64_t base = row_offsets[r];
            for (int64_t j = 0; j < widths[g]; ++j)
                row[j] = data[positions[base + j]];
            for (int64_t p = pair_offsets[g]; p < pair_offsets[g + 1]; ++p)
                out[targets[p]] += row[first[p]] * row[second[p]];
        }
    free(row);
    return 0;
}
