/* Adaptive sampling: per-pixel convergence and the active-pixel list (pyrt/adaptive.py).
 *
 * At each checkpoint (a fixed sample count, the same for every active pixel) the host runs,
 * over all pixels:
 *   pixel_scores    one work item per block of ADAPTIVE_BLOCK pixels in raster order: each
 *                   pixel's score (below) and the block's sum of finite scores;
 *   mean_score      one work item: the mean of the finite scores, the blocks summed in order;
 *   decide_blocks   which pixels stay active, and how many in each block;
 *   scan_blocks     one work item: each block's offset in the list, and the total;
 *   scatter_blocks  the active pixels' indices in raster order into `active`;
 * and reads back the total alone. Blocks are walked in order by one work item each, so scores,
 * sums and the list are the same for any device, thread count or pass split. */

#define ADAPTIVE_BLOCK 256
#define ESTIMATOR_PYRT 0
#define ESTIMATOR_CYCLES 1

/* The pixels [begin, end) of a block; false past the last block. */
inline bool block_pixels(uint block, uint pixels, uint* begin, uint* end) {
    *begin = block * ADAPTIVE_BLOCK;
    *end = min(*begin + ADAPTIVE_BLOCK, pixels);
    return *begin < pixels;
}

/* The relative variance of one sample, mean over channels of s^2 / (mean^2 + eps); +inf while
 * it is unknown (fewer than two finite samples). */
inline float relative_variance(PixelStats st) {
    if (st.count < 2.0f) return INF_F;
    float3 mean = V3(st.mean) + V3(st.mean_lo);
    float3 r = V3(st.m2) / (st.count - 1.0f) / (mean * mean + RELATIVE_EPSILON);
    return (r.x + r.y + r.z) / 3.0f;
}

/* The lower median of a[0 .. n) (n <= 9), by insertion sort. */
inline float lower_median(float* a, int n) {
    for (int i = 1; i < n; ++i) {
        float v = a[i];
        int j = i - 1;
        while (j >= 0 && a[j] > v) {
            a[j + 1] = a[j];
            --j;
        }
        a[j + 1] = v;
    }
    return a[(n - 1) / 2];
}

/* pyrt's score: sqrt of the pixel's relative variance, or of the median of its 3x3
 * neighbourhood's if that is larger (a pixel whose first samples happen to agree takes its
 * neighbours' noise; one firefly does not raise its neighbours'). */
inline float pyrt_score(__global const PixelStats* stats, int x, int y, int width, int height) {
    float r[9];
    int n = 0;
    for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
            int xx = x + dx, yy = y + dy;
            if (xx < 0 || yy < 0 || xx >= width || yy >= height) continue;
            r[n++] = relative_variance(stats[yy * width + xx]);
        }
    }
    float own = relative_variance(stats[y * width + x]);
    return sqrt(fmax(own, lower_median(r, n)));
}

/* Cycles' score (Dammertz et al. 2010, as Cycles computes it): the difference between the mean
 * of all samples and twice the mean of the even-indexed half, summed over channels, relative
 * to sqrt of the summed intensity. */
inline float cycles_score(PixelStats st, float4 even) {
    if (st.count < 2.0f) return INF_F;
    float even_share = 2.0f * even.w / st.count; /* 1 for an even count */
    float3 mean = V3(st.mean) + V3(st.mean_lo);
    float3 diff = fabs(mean - even_share * even.xyz);
    return (diff.x + diff.y + diff.z) / (1e-4f + sqrt(fmax(mean.x + mean.y + mean.z, 0.0f)));
}

__kernel void pixel_scores(__global const PixelStats* stats, __global const float4* even_means, /* even, odd */
                           int width, int height, int estimator, __global float* score,
                           __global float* block_sum, __global uint* block_finite) {
    uint block = get_global_id(0), begin, end;
    if (!block_pixels(block, (uint)(width * height), &begin, &end)) return;
    float sum = 0.0f;
    uint finite = 0;
    for (uint p = begin; p < end; ++p) {
        int x = (int)(p % (uint)width), y = (int)(p / (uint)width);
        float s = estimator == ESTIMATOR_CYCLES ? cycles_score(stats[p], even_means[2 * p])
                                                : pyrt_score(stats, x, y, width, height);
        score[p] = s;
        if (isfinite(s)) {
            sum += s;
            finite += 1;
        }
    }
    block_sum[block] = sum;
    block_finite[block] = finite;
}

/* The mean of the finite scores (Kahan-summed in block order) into result[0]. */
__kernel void mean_score(__global const float* block_sum, __global const uint* block_finite,
                         uint blocks, __global float* result) {
    if (get_global_id(0) != 0) return;
    float sum = 0.0f, carry = 0.0f;
    uint finite = 0;
    for (uint b = 0; b < blocks; ++b) {
        float y = block_sum[b] - carry;
        float t = sum + y;
        carry = (t - sum) - y;
        sum = t;
        finite += block_finite[b];
    }
    result[0] = finite > 0 ? sum / (float)finite : 0.0f;
}

/* Whether an active pixel goes on. pyrt: while score * mean_score / n >= threshold^2 (the
 * allocation n proportional to the score that minimises the image's mean relative MSE, which
 * is then about threshold^2). Cycles: while its score or an active 3x3 neighbour's is at
 * least the threshold (the one-pixel dilation of the unconverged mask). */
__kernel void decide_blocks(__global const PixelStats* stats, __global const float* score,
                            int width, int height, int estimator,
                            __global const float* mean_result, float threshold, __global const uchar* active_in,
                            __global uchar* active_out, __global uint* block_count) {
    uint block = get_global_id(0), begin, end;
    if (!block_pixels(block, (uint)(width * height), &begin, &end)) return;
    uint kept = 0;
    float mean_score = mean_result[0];
    for (uint p = begin; p < end; ++p) {
        bool on = false;
        if (active_in[p]) {
            if (estimator == ESTIMATOR_CYCLES) {
                int x = (int)(p % (uint)width), y = (int)(p / (uint)width);
                for (int dy = -1; dy <= 1 && !on; ++dy) {
                    for (int dx = -1; dx <= 1; ++dx) {
                        int xx = x + dx, yy = y + dy;
                        if (xx < 0 || yy < 0 || xx >= width || yy >= height) continue;
                        int q = yy * width + xx;
                        if (active_in[q] && !(score[q] < threshold)) on = true;
                    }
                }
            } else {
                float error2 = score[p] * mean_score / fmax(stats[p].count, 1.0f);
                on = !(error2 < threshold * threshold); /* a NaN or inf score keeps it on */
            }
        }
        active_out[p] = on ? 1 : 0;
        kept += on ? 1u : 0u;
    }
    block_count[block] = kept;
}

/* Exclusive prefix sum of the blocks' counts into block_offset; the total into total[0]. */
__kernel void scan_blocks(__global const uint* block_count, uint blocks,
                          __global uint* block_offset, __global uint* total) {
    if (get_global_id(0) != 0) return;
    uint at = 0;
    for (uint b = 0; b < blocks; ++b) {
        block_offset[b] = at;
        at += block_count[b];
    }
    total[0] = at;
}

__kernel void scatter_blocks(__global const uchar* active_flags, int pixel_count,
                             __global const uint* block_offset, __global uint* active) {
    uint block = get_global_id(0), begin, end;
    if (!block_pixels(block, (uint)pixel_count, &begin, &end)) return;
    uint at = block_offset[block];
    for (uint p = begin; p < end; ++p) {
        if (active_flags[p]) active[at++] = p;
    }
}
