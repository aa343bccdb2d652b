/* The error of the image rendered so far, after every pass (pyrt/error_tracking.py).
 *
 * error_sums: one work item per block of ERROR_BLOCK pixels in raster order sums, over the
 * block's pixels and channels, with x the pixel's mean and y the reference:
 *   [0] relMSE terms  (x - y)^2 / (y^2 + RELATIVE_EPSILON)
 *   [1] MSE terms     (x - y)^2
 *   [2] SMAPE terms   |x - y| / (|x| + |y| + RELATIVE_EPSILON)
 *   [3] the estimated relMSE, with no reference: the variance of the mean s^2 / n relative to
 *       x^2 + RELATIVE_EPSILON (the expected relMSE of an unbiased pixel whose mean is near y)
 *   [4] the pixels of [3] whose variance is unknown yet (fewer than two finite samples)
 * The formulas are pyrt/metrics.py's; the host adds the blocks in float64, in order, so a
 * record is the same for any thread count. Only the block sums are read back. */

#define ERROR_BLOCK 256
#define ERROR_TERMS 5

__kernel void error_sums(__global const PixelStats* stats, __global const float* reference,
                         uint pixels, uint has_reference, __global float* sums) {
    uint block = get_global_id(0);
    uint begin = block * ERROR_BLOCK;
    if (begin >= pixels) return;
    uint end = min(begin + ERROR_BLOCK, pixels);
    float3 relative = 0.0f, squared = 0.0f, symmetric = 0.0f, estimated = 0.0f;
    float unknown = 0.0f;
    for (uint p = begin; p < end; ++p) {
        PixelStats st = stats[p];
        float3 x = V3(st.mean) + V3(st.mean_lo);
        if (has_reference) {
            float3 y = vload3(p, reference);
            float3 d = x - y;
            relative += d * d / (y * y + RELATIVE_EPSILON);
            squared += d * d;
            symmetric += fabs(d) / (fabs(x) + fabs(y) + RELATIVE_EPSILON);
        }
        if (st.count >= 2.0f) {
            float3 variance_of_mean = V3(st.m2) / ((st.count - 1.0f) * st.count);
            estimated += variance_of_mean / (x * x + RELATIVE_EPSILON);
        } else {
            unknown += 1.0f;
        }
    }
    __global float* out = sums + ERROR_TERMS * block;
    out[0] = relative.x + relative.y + relative.z;
    out[1] = squared.x + squared.y + squared.z;
    out[2] = symmetric.x + symmetric.y + symmetric.z;
    out[3] = estimated.x + estimated.y + estimated.z;
    out[4] = unknown;
}
