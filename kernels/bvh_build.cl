/* BVH construction on the device (pyrt/bvh_device.py drives these kernels and documents the
 * steps). Its own program, built once per device like kernels/denoise.cl; it shares no code with
 * the render program.
 *
 * 1. morton_keys: each primitive's centroid quantized to a 2^b per axis grid over the
 *    centroids' bounds, its three b-bit coordinates interleaved bit by bit (a Morton code, a
 *    z-order curve), above the primitive's index in one 64-bit key, so that sorting the keys (on
 *    the host) gives a strict order and the permutation at once.
 * 2. PLOC (parallel locally-ordered clustering, Meister and Bittner 2018): the sorted primitives
 *    are the first clusters. Each pass, every cluster finds its nearest neighbour among the
 *    `radius` clusters before and after it in the curve's order, the distance being the surface
 *    area of the box around both (ploc_nearest); clusters that are each other's nearest
 *    neighbour merge into a new node, which takes the place of the left one, and the list is
 *    compacted (ploc_blocks). Because the pair distance below is a strict total order on
 *    pairs, the smallest pair of any pass is mutual, so every pass merges at least one pair.
 * 3. sah_up: with the passes' node ranges visited in creation order (children before parents),
 *    each node's primitive count and its cheapest SAH cost as a subtree: either one leaf of all
 *    its primitives (allowed up to max_leaf of them) or an interior node over its children's
 *    best subtrees. The tree that a renderer gets is the one these choices describe.
 * 4. order_down: from the root down (the ranges in reverse), each node's first position in the
 *    leaf order (its left child starts where it starts, its right child after the left child's
 *    primitives), its depth, and whether it is part of the final tree (every ancestor interior).
 */

/* Spreads the low 21 bits of v so that bit k lands on bit 3k: each step copies the bits up by
 * a shift (x | x << s) and the mask keeps the copies that land where the interleaved layout
 * wants them, halving the groups' size (16, 8, 4, 2, 1 bits) step by step. */
static ulong spread_bits(ulong v) {
    v &= 0x1ffffful;
    v = (v | v << 32) & 0x1f00000000fffful;
    v = (v | v << 16) & 0x1f0000ff0000fful;
    v = (v | v << 8) & 0x100f00f00f00f00ful;
    v = (v | v << 4) & 0x10c30c30c30c30c3ul;
    v = (v | v << 2) & 0x1249249249249249ul;
    return v;
}

/* lo, hi: the primitives' boxes, 3 floats each. origin and scale map the centroids' bounds to
 * [0, 2^bits) per axis (scale 0 on an axis where all centroids are equal); the key is the
 * 3 * bits-bit Morton code above index_bits bits of the primitive's index (pyrt/bvh_device.py
 * picks bits = (64 - index_bits) / 3, at most 21). */
__kernel void morton_keys(__global const float *lo, __global const float *hi, const float4 origin,
                          const float4 scale, const int n, const int bits, const int index_bits,
                          __global ulong *keys) {
    int i = get_global_id(0);
    if (i >= n) return;
    float3 c = 0.5f * (vload3(i, lo) + vload3(i, hi));
    float top = (float)((1 << bits) - 1);
    float3 q = clamp((c - origin.xyz) * scale.xyz, 0.0f, top);
    ulong code = (spread_bits((ulong)q.x) << 2) | (spread_bits((ulong)q.y) << 1) |
                 spread_bits((ulong)q.z);
    keys[i] = (code << index_bits) | (ulong)(uint)i;
}

/* Leaves: node k is the k-th primitive of the sorted order, its box the primitive's box; the
 * clusters start as the leaves (the first pass reads their boxes here, not from a copy). The
 * leaves' SAH data are filled here too: one primitive, and the cost of testing it (weighted by
 * its box's half area, like every cost below). */
static float half_area(float4 lo, float4 hi) {
    float4 d = fmax(hi - lo, 0.0f);
    return d.x * d.y + d.y * d.z + d.z * d.x;
}

__kernel void init_leaves(__global const float *lo, __global const float *hi,
                          __global const ulong *sorted_keys, const ulong index_mask,
                          const int n, const float intersect_cost, __global float4 *node_lo,
                          __global float4 *node_hi, __global int *c_id, __global int *node_count,
                          __global float *node_cost, __global uchar *node_leaf) {
    int k = get_global_id(0);
    if (k >= n) return;
    int p = (int)(sorted_keys[k] & index_mask);
    float4 l = (float4)(vload3(p, lo), 0.0f);
    float4 h = (float4)(vload3(p, hi), 0.0f);
    node_lo[k] = l;
    node_hi[k] = h;
    c_id[k] = k;
    node_count[k] = 1;
    node_cost[k] = intersect_cost * half_area(l, h);
    node_leaf[k] = 1;
}

/* Is pair (i, j) closer than pair (i, b) at equal distance? Pairs are ordered by the distance,
 * then by their gap in the list, then pairs whose left cluster sits at an even position first,
 * then by the left position: a strict total order, the same seen from either cluster of a pair.
 * The gap and parity steps matter for equal boxes (coincident primitives): there every cluster
 * pairs with its even-positioned neighbour, so a pass halves the list instead of merging one
 * pair (the first one) at a time, and the tree over them is balanced instead of a chain. */
static bool tie_before(int i, int j, int b) {
    int gj = abs(i - j), gb = abs(i - b);
    if (gj != gb) return gj < gb;
    int mj = min(i, j), mb = min(i, b);
    int ej = mj & 1, eb = mb & 1;
    if (ej != eb) return ej < eb;
    return mj < mb;
}

/* The passes' state stays on the device, so the host enqueues pass after pass without waiting
 * for each one's merge count: state[slot] = (clusters entering the pass, its first new node id).
 * A pass entered with at most `tail` clusters does nothing (the host's passes take over), so
 * the host may enqueue one pass more than needed while it reads the counts a pass late. */
static int pass_count(__global const int4 *state, int slot, int tail) {
    int count = state[slot].x;
    return count > tail ? count : 0;
}

__kernel void ploc_nearest(__global const float4 *c_lo, __global const float4 *c_hi,
                           __global const int4 *state, const int slot, const int tail,
                           const int radius, __global int *nearest) {
    int i = get_global_id(0);
    int count = pass_count(state, slot, tail);
    if (i >= count) return;
    float4 lo = c_lo[i], hi = c_hi[i];
    int first = max(0, i - radius), last = min(count - 1, i + radius);
    float best = INFINITY;
    int best_j = i == 0 ? 1 : i - 1;
    for (int j = first; j <= last; j++) {
        if (j == i) continue;
        float a = half_area(fmin(lo, c_lo[j]), fmax(hi, c_hi[j]));
        if (a < best || (a == best && tie_before(i, j, best_j))) {
            best = a;
            best_j = j;
        }
    }
    nearest[i] = best_j;
}

/* The list's compaction after a pass, in blocks of `block` clusters, one work-item each: the
 * first kernel counts what a block keeps and merges (all clusters but the right one of a mutual
 * pair stay; the left one of each pair merges), ploc_scan_blocks turns the counts into each
 * block's first destination and first new node id (exclusive prefix sums, one work-item: a few
 * thousand blocks) and the next pass's state, and the last kernel walks each block again,
 * merging pairs into new nodes and writing the compacted list. */
static void ploc_block_counts(__global const int *nearest, __global const int4 *state,
                              const int slot, const int tail, const int block,
                              __global int2 *sums) {
    int b = get_global_id(0);
    int count = pass_count(state, slot, tail);
    int first = b * block;
    if (first >= count) return;
    int last = min(count, first + block);
    int keep = 0, merge = 0;
    for (int i = first; i < last; i++) {
        int j = nearest[i];
        bool mutual = nearest[j] == i;
        keep += !mutual || i < j;
        merge += mutual && i < j;
    }
    sums[b] = (int2)(keep, merge);
}

static void ploc_scan_blocks(__global const int2 *sums, __global int4 *state, const int slot,
                             const int next_slot, const int tail, const int block,
                             __global int2 *offsets) {
    if (get_global_id(0) != 0) return;
    int4 in = state[slot];
    int count = pass_count(state, slot, tail);
    int blocks = (count + block - 1) / block;
    int2 sum = (int2)(0, 0);
    for (int b = 0; b < blocks; b++) {
        offsets[b] = sum;
        sum += sums[b];
    }
    state[next_slot] = (int4)(in.x - sum.y, in.y + sum.y, 0, 0);
}

static void ploc_merge_blocks(__global const float4 *c_lo, __global const float4 *c_hi,
                              __global const int *c_id, __global const int *nearest,
                              __global const int2 *offsets, __global const int4 *state,
                              const int slot, const int tail, const int block,
                              __global float4 *out_lo, __global float4 *out_hi,
                              __global int *out_id, __global float4 *node_lo,
                              __global float4 *node_hi, __global int2 *children) {
    int b = get_global_id(0);
    int count = pass_count(state, slot, tail);
    int next_id = state[slot].y;
    int first = b * block;
    if (first >= count) return;
    int last = min(count, first + block);
    int dest = offsets[b].x, node = next_id + offsets[b].y;
    for (int i = first; i < last; i++) {
        int j = nearest[i];
        bool mutual = nearest[j] == i;
        if (mutual && i > j) continue;
        float4 lo = c_lo[i], hi = c_hi[i];
        int id = c_id[i];
        if (mutual) {
            lo = fmin(lo, c_lo[j]);
            hi = fmax(hi, c_hi[j]);
            node_lo[node] = lo;
            node_hi[node] = hi;
            children[node] = (int2)(id, c_id[j]);
            id = node++;
        }
        out_lo[dest] = lo;
        out_hi[dest] = hi;
        out_id[dest] = id;
        dest++;
    }
}

/* The three steps of a pass's compaction as one kernel (mode 0 ploc_block_counts, 1
 * ploc_scan_blocks, 2 ploc_merge_blocks), all launched with the same arguments: PoCL compiles
 * each kernel of a program on its own (about 0.1 CPU s each on a cold build). */
__kernel void ploc_blocks(const int mode, __global const float4 *c_lo,
                          __global const float4 *c_hi, __global const int *c_id,
                          __global const int *nearest, __global int2 *sums,
                          __global int2 *offsets, __global int4 *state, const int slot,
                          const int next_slot, const int tail, const int block,
                          __global float4 *out_lo, __global float4 *out_hi, __global int *out_id,
                          __global float4 *node_lo, __global float4 *node_hi,
                          __global int2 *children) {
    if (mode == 0)
        ploc_block_counts(nearest, state, slot, tail, block, sums);
    else if (mode == 1)
        ploc_scan_blocks(sums, state, slot, next_slot, tail, block, offsets);
    else
        ploc_merge_blocks(c_lo, c_hi, c_id, nearest, offsets, state, slot, tail, block, out_lo,
                          out_hi, out_id, node_lo, node_hi, children);
}

/* Nodes first .. first + count - 1 (one pass's, whose children are all older). A node's best
 * subtree costs traversal_cost * A + the children's best costs as an interior node, and
 * intersect_cost * primitives * A as one leaf, which it may be if it holds at most max_leaf
 * primitives; A is the node's half area (the ratios to the root's are the SAH's probabilities). */
static void sah_up(__global const float4 *node_lo, __global const float4 *node_hi,
                   __global const int2 *children, const int first, const int count,
                   const float traversal_cost, const float intersect_cost, const int max_leaf,
                   __global int *node_count, __global float *node_cost,
                   __global uchar *node_leaf) {
    int k = get_global_id(0);
    if (k >= count) return;
    int m = first + k;
    int2 c = children[m];
    int prims = node_count[c.x] + node_count[c.y];
    float area = half_area(node_lo[m], node_hi[m]);
    float interior = traversal_cost * area + node_cost[c.x] + node_cost[c.y];
    float leaf = intersect_cost * (float)prims * area;
    bool as_leaf = prims <= max_leaf && leaf <= interior;
    node_count[m] = prims;
    node_cost[m] = as_leaf ? leaf : interior;
    node_leaf[m] = as_leaf ? 1 : 0;
}

/* The last clusters' primitive counts and SAH costs, for the host's passes over them. */
static void gather_clusters(__global const int *c_id, const int count,
                            __global const int *node_count, __global const float *node_cost,
                            __global int *out_count, __global float *out_cost) {
    int k = get_global_id(0);
    if (k >= count) return;
    out_count[k] = node_count[c_id[k]];
    out_cost[k] = node_cost[c_id[k]];
}

/* ... and their start, depth and kept flag as the host's passes set them (the nodes those made
 * are copied in one range). */
static void scatter_clusters(__global const int *c_id, const int count,
                             __global const int *start, __global const int *depth,
                             __global const uchar *kept, __global int *node_start,
                             __global int *node_depth, __global uchar *node_kept) {
    int k = get_global_id(0);
    if (k >= count) return;
    int m = c_id[k];
    node_start[m] = start[k];
    node_depth[m] = depth[k];
    node_kept[m] = kept[k];
}

/* The same ranges from the root down: node_start, node_depth and node_kept of the children
 * from their parent's (the root's are set by the host: start 0, depth 0, kept). */
static void order_down(__global const int2 *children, const int first, const int count,
                       __global const int *node_count, __global const uchar *node_leaf,
                       __global int *node_start, __global int *node_depth,
                       __global uchar *node_kept) {
    int k = get_global_id(0);
    if (k >= count) return;
    int m = first + k;
    int2 c = children[m];
    int start = node_start[m];
    uchar kept = node_kept[m] && !node_leaf[m];
    node_start[c.x] = start;
    node_start[c.y] = start + node_count[c.x];
    node_depth[c.x] = node_depth[m] + 1;
    node_depth[c.y] = node_depth[m] + 1;
    node_kept[c.x] = kept;
    node_kept[c.y] = kept;
}

/* sah_up (mode 0) and order_down (mode 1), one kernel over a pass's nodes (as ploc_blocks). */
__kernel void node_pass(const int mode, __global const float4 *node_lo,
                        __global const float4 *node_hi, __global const int2 *children,
                        const int first, const int count, const float traversal_cost,
                        const float intersect_cost, const int max_leaf, __global int *node_count,
                        __global float *node_cost, __global uchar *node_leaf,
                        __global int *node_start, __global int *node_depth,
                        __global uchar *node_kept) {
    if (mode == 0)
        sah_up(node_lo, node_hi, children, first, count, traversal_cost, intersect_cost, max_leaf,
               node_count, node_cost, node_leaf);
    else
        order_down(children, first, count, node_count, node_leaf, node_start, node_depth,
                   node_kept);
}

/* gather_clusters (mode 0: rows_a, rows_b from the nodes' count and cost) and scatter_clusters
 * (mode 1: the nodes' start, depth, kept from rows_a, rows_b, rows_kept), one kernel. */
__kernel void cluster_rows(const int mode, __global const int *c_id, const int count,
                           __global int *node_count, __global float *node_cost,
                           __global int *node_start, __global int *node_depth,
                           __global uchar *node_kept, __global int *rows_a, __global int *rows_b,
                           __global uchar *rows_kept) {
    if (mode == 0)
        gather_clusters(c_id, count, node_count, node_cost, rows_a, (__global float *)rows_b);
    else
        scatter_clusters(c_id, count, rows_a, rows_b, rows_kept, node_start, node_depth,
                         node_kept);
}

/* The leaf order: the primitive of leaf k (sorted position k) goes to its node's start. */
__kernel void scatter_order(__global const ulong *sorted_keys, const ulong index_mask,
                            __global const int *node_start, const int n, __global int *order) {
    int k = get_global_id(0);
    if (k >= n) return;
    order[node_start[k]] = (int)(sorted_keys[k] & index_mask);
}

/* The kernels only some builds use, in the program only where BVH_EXTRAS is defined
 * (pyrt/bvh_device.py builds that one on demand): every kernel of a program costs its cold
 * build and binary, and a default build uses neither gather_kept nor the least-SAH collapse. */
#ifdef BVH_EXTRAS
/* The final tree's nodes, renumbered by the host (old[k]: the node that becomes node k): boxes,
 * and (first leaf position, primitives, depth) per node. */
__kernel void gather_kept(__global const int *old, const int count,
                          __global const float4 *node_lo, __global const float4 *node_hi,
                          __global const int *node_start, __global const int *node_count,
                          __global const int *node_depth, __global float4 *out_lo,
                          __global float4 *out_hi, __global int4 *out_info) {
    int k = get_global_id(0);
    if (k >= count) return;
    int m = old[k];
    out_lo[k] = node_lo[m];
    out_hi[k] = node_hi[m];
    out_info[k] = (int4)(node_start[m], node_count[m], node_depth[m], 0);
}
#endif

/* 5. The collapse into wide nodes, as pyrt/bvh.py _collapse does it (its numpy is the reference
 * the tests compare these with, record for record), on the tree of steps 1-4 as it lies on the
 * device. A wide node starts from a binary node's two children and opens, `width` - 2 times,
 * its interior slot of largest area (the first of equal ones), while one is left; its interior
 * slots become the next wave of wide nodes, in slot order. The areas are the reference's: in
 * double, relative to the root's, no contractions (ties must break as there). */
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#pragma OPENCL FP_CONTRACT OFF

#define MAX_WIDTH 8

static double area_score(__global const uchar *node_leaf, __global const float4 *node_lo,
                         __global const float4 *node_hi, int m, double root_area) {
    if (node_leaf[m]) return -1.0;
    float4 l = node_lo[m], h = node_hi[m];
    double dx = fmax((double)h.x - (double)l.x, 0.0);
    double dy = fmax((double)h.y - (double)l.y, 0.0);
    double dz = fmax((double)h.z - (double)l.z, 0.0);
    return 2.0 * (dx * dy + dy * dz + dz * dx) / root_area;
}

/* Wide nodes first .. first + count - 1 (one wave; wide_node: their binary nodes): their slots'
 * binary nodes (-1: empty) and how many are interior. */
__kernel void collapse_open(__global const int *wide_node, const int first, const int count,
                            const int width, __global const int2 *children,
                            __global const uchar *node_leaf, __global const float4 *node_lo,
                            __global const float4 *node_hi, const double root_area,
                            __global int *slot_node, __global int *inner_count) {
    int k = get_global_id(0);
    if (k >= count) return;
    int w = first + k;
    int slots[MAX_WIDTH];
    double score[MAX_WIDTH];
    int2 c = children[wide_node[w]];
    slots[0] = c.x;
    slots[1] = c.y;
    score[0] = area_score(node_leaf, node_lo, node_hi, c.x, root_area);
    score[1] = area_score(node_leaf, node_lo, node_hi, c.y, root_area);
    for (int s = 2; s < width; s++) {
        int best = 0;
        for (int j = 1; j < s; j++)
            if (score[j] > score[best]) best = j;
        if (score[best] >= 0.0) {
            int2 o = children[slots[best]];
            slots[best] = o.x;
            slots[s] = o.y;
            score[best] = area_score(node_leaf, node_lo, node_hi, o.x, root_area);
            score[s] = area_score(node_leaf, node_lo, node_hi, o.y, root_area);
        } else {
            slots[s] = -1;
            score[s] = -1.0;
        }
    }
    int inner = 0;
    for (int s = 0; s < width; s++) {
        slot_node[w * width + s] = slots[s];
        inner += slots[s] >= 0 && !node_leaf[slots[s]];
    }
    inner_count[w] = inner;
}

/* One work-item: the wave's exclusive prefix sums of interior slots (the next wave's ids), and
 * the next wave's size in wave_size[0]. */
__kernel void collapse_scan(__global const int *inner_count, const int first, const int count,
                            __global int *offsets, __global int *wave_size) {
    if (get_global_id(0) != 0) return;
    int sum = 0;
    for (int k = 0; k < count; k++) {
        offsets[k] = sum;
        sum += inner_count[first + k];
    }
    wave_size[0] = sum;
}

/* The next wave (ids from first + count on, in slot order) and each slot's wide node (-1: none). */
__kernel void collapse_next(const int first, const int count, const int width,
                            __global const int *offsets, __global const int *slot_node,
                            __global const uchar *node_leaf, __global int *wide_node,
                            __global int *slot_wide) {
    int k = get_global_id(0);
    if (k >= count) return;
    int w = first + k;
    int dest = first + count + offsets[k];
    for (int s = 0; s < width; s++) {
        int m = slot_node[w * width + s];
        int child = -1;
        if (m >= 0 && !node_leaf[m]) {
            wide_node[dest] = m;
            child = dest++;
        }
        slot_wide[w * width + s] = child;
    }
}

/* Waves from the last up: wide nodes in each subtree, and the stack entries a visit may push
 * (all interior slots but the one descended into). */
__kernel void collapse_sizes(const int first, const int count, const int width,
                             __global const int *slot_wide, __global int *size,
                             __global int *pushes) {
    int k = get_global_id(0);
    if (k >= count) return;
    int w = first + k;
    int total = 1, inner = 0;
    for (int s = 0; s < width; s++) {
        int c = slot_wide[w * width + s];
        if (c >= 0) {
            total += size[c];
            inner++;
        }
    }
    size[w] = total;
    pushes[w] = max(inner - 1, 0);
}

/* Waves from the root down: depth-first positions (a node's first interior child right after
 * it, each next one after the previous one's subtree) and the stack depth on entering. */
__kernel void collapse_positions(const int first, const int count, const int width,
                                 __global const int *slot_wide, __global const int *size,
                                 __global const int *pushes, __global int *position,
                                 __global int *stack) {
    int k = get_global_id(0);
    if (k >= count) return;
    int w = first + k;
    int next = position[w] + 1, entry = stack[w] + pushes[w];
    for (int s = 0; s < width; s++) {
        int c = slot_wide[w * width + s];
        if (c >= 0) {
            position[c] = next;
            stack[c] = entry;
            next += size[c];
        }
    }
}

/* The records (layout.bvh_node(width): lo[3][width], hi[3][width], child[width],
 * count[width], as 32-bit words), at each wide node's position; stats[0] the deepest leaf's
 * depth, stats[1] the traversal stack bound, stats[2] the leaves. */
__kernel void collapse_write(const int count, const int width, __global const int *slot_node,
                             __global const int *slot_wide, __global const int *position,
                             __global const int *stack, __global const int *pushes,
                             __global const float4 *node_lo, __global const float4 *node_hi,
                             __global const int *node_start, __global const int *node_count,
                             __global const int *node_depth, __global uint *records,
                             __global int *stats) {
    int w = get_global_id(0);
    if (w >= count) return;
    __global uint *r = records + (size_t)position[w] * (size_t)(8 * width);
    int leaves = 0, deepest = 0;
    for (int s = 0; s < width; s++) {
        int m = slot_node[w * width + s];
        float4 l = (float4)(INFINITY), h = (float4)(-INFINITY);
        int child = 0, prims = -1;
        if (m >= 0) {
            l = node_lo[m];
            h = node_hi[m];
            int c = slot_wide[w * width + s];
            if (c >= 0) {
                child = position[c];
                prims = 0;
            } else {
                child = node_start[m];
                prims = node_count[m];
                leaves++;
                deepest = max(deepest, node_depth[m]);
            }
        }
        r[s] = as_uint(l.x);
        r[width + s] = as_uint(l.y);
        r[2 * width + s] = as_uint(l.z);
        r[3 * width + s] = as_uint(h.x);
        r[4 * width + s] = as_uint(h.y);
        r[5 * width + s] = as_uint(h.z);
        r[6 * width + s] = (uint)child;
        r[7 * width + s] = (uint)prims;
    }
    atomic_max(&stats[0], deepest);
    atomic_max(&stats[1], stack[w] + pushes[w]);
    atomic_add(&stats[2], leaves);
}

#ifdef BVH_EXTRAS
/* The least-SAH collapse (DeviceTree.wide(sah=True)): cost[(m - base) * width + i - 1], base = n, is the least SAH
 * cost (half areas, as sah_up's) of interior node m's subtree as at most i slots of a wide
 * node: one slot (m itself: a wide node of its own, traversal_cost * A plus its children's
 * best split of all `width` slots) or, for i >= 2, m's i slots split between its children.
 * A leaf is one slot at any i. Filled pass by pass like sah_up (children first). */
static float slot_cost(__global const uchar *node_leaf, __global const int *node_count,
                       __global const float4 *node_lo, __global const float4 *node_hi,
                       __global const float *cost, float intersect_cost, int width, int base,
                       int x, int i) {
    if (node_leaf[x]) return intersect_cost * (float)node_count[x] * half_area(node_lo[x], node_hi[x]);
    return cost[(x - base) * width + i - 1];
}

/* The best split of j slots between x's children: the left child's share (first of equal). */
static int best_split(__global const uchar *node_leaf, __global const int *node_count,
                      __global const float4 *node_lo, __global const float4 *node_hi,
                      __global const float *cost, float intersect_cost, int width, int base,
                      int2 c, int j, float *best_cost) {
    int best = 1;
    float least = INFINITY;
    for (int k = 1; k < j; k++) {
        float v = slot_cost(node_leaf, node_count, node_lo, node_hi, cost, intersect_cost, width,
                            base, c.x, k) +
                  slot_cost(node_leaf, node_count, node_lo, node_hi, cost, intersect_cost, width,
                            base, c.y, j - k);
        if (v < least) {
            least = v;
            best = k;
        }
    }
    *best_cost = least;
    return best;
}

static void node_cost(__global const int2 *children, int m, int width,
                      __global const uchar *node_leaf, __global const int *node_count,
                      __global const float4 *node_lo, __global const float4 *node_hi,
                      float traversal_cost, float intersect_cost, int base, __global float *cost) {
    int2 c = children[m];
    float left[MAX_WIDTH], right[MAX_WIDTH];  /* the children's costs as 1..width slots */
    for (int i = 1; i < width; i++) {
        left[i] = slot_cost(node_leaf, node_count, node_lo, node_hi, cost, intersect_cost, width,
                            base, c.x, i);
        right[i] = slot_cost(node_leaf, node_count, node_lo, node_hi, cost, intersect_cost,
                             width, base, c.y, i);
    }
    float split[MAX_WIDTH + 1];  /* best_split's least cost of j slots */
    for (int j = 2; j <= width; j++) {
        float least = INFINITY;
        for (int i = 1; i < j; i++) least = fmin(least, left[i] + right[j - i]);
        split[j] = least;
    }
    float one = traversal_cost * half_area(node_lo[m], node_hi[m]) + split[width];
    cost[(m - base) * width] = one;
    for (int j = 2; j <= width; j++) cost[(m - base) * width + j - 1] = fmin(one, split[j]);
}

/* The costs of one PLOC pass's nodes first..first+count-1, an item each. */
__kernel void collapse_cost(__global const int2 *children, const int first, const int count,
                            const int width, __global const uchar *node_leaf,
                            __global const uchar *node_kept, __global const int *node_count,
                            __global const float4 *node_lo, __global const float4 *node_hi,
                            const float traversal_cost, const float intersect_cost,
                            const int base, __global float *cost) {
    int k = get_global_id(0);
    if (k >= count) return;
    int m = first + k;
    if (!node_kept[m] || node_leaf[m]) return;
    node_cost(children, m, width, node_leaf, node_count, node_lo, node_hi, traversal_cost,
              intersect_cost, base, cost);
}

/* The costs of nodes first..first+count-1 of many small passes in one item, in id order (a
 * node's children have lower ids): one launch for the host's passes, not one each. */
__kernel void collapse_cost_serial(__global const int2 *children, const int first,
                                   const int count, const int width,
                                   __global const uchar *node_leaf,
                                   __global const uchar *node_kept,
                                   __global const int *node_count,
                                   __global const float4 *node_lo,
                                   __global const float4 *node_hi, const float traversal_cost,
                                   const float intersect_cost, const int base,
                                   __global float *cost) {
    if (get_global_id(0) != 0) return;
    for (int m = first; m < first + count; m++) {
        if (!node_kept[m] || node_leaf[m]) continue;
        node_cost(children, m, width, node_leaf, node_count, node_lo, node_hi, traversal_cost,
                  intersect_cost, base, cost);
    }
}

/* collapse_open's slots by the costs: the wide node's `width` slots split between its children
 * as the least cost has them, each share of j >= 2 slots split again unless one slot costs no
 * more. Slots in the tree's left-to-right order. */
__kernel void collapse_open_sah(__global const int *wide_node, const int first, const int count,
                                const int width, __global const int2 *children,
                                __global const uchar *node_leaf, __global const int *node_count,
                                __global const float4 *node_lo, __global const float4 *node_hi,
                                __global const float *cost, const float intersect_cost,
                                const int base, __global int *slot_node,
                                __global int *inner_count) {
    int k = get_global_id(0);
    if (k >= count) return;
    int w = first + k;
    int stack_node[MAX_WIDTH], stack_slots[MAX_WIDTH];
    int top = 0, used = 0, inner = 0;
    stack_node[top] = wide_node[w];
    stack_slots[top++] = -width;  /* the wide node itself: always split */
    while (top > 0) {
        int x = stack_node[--top], j = stack_slots[top];
        bool root = j < 0;
        j = abs(j);
        if (!root && (j == 1 || node_leaf[x])) {
            slot_node[w * width + used++] = x;
            inner += !node_leaf[x];
            continue;
        }
        int2 c = children[x];
        float split;
        int left = best_split(node_leaf, node_count, node_lo, node_hi, cost, intersect_cost,
                              width, base, c, j, &split);
        if (!root && cost[(x - base) * width] <= split) {
            slot_node[w * width + used++] = x;
            inner++;
            continue;
        }
        stack_node[top] = c.y;
        stack_slots[top++] = j - left;
        stack_node[top] = c.x;
        stack_slots[top++] = left;
    }
    for (int s = used; s < width; s++) slot_node[w * width + s] = -1;
    inner_count[w] = inner;
}
#endif /* BVH_EXTRAS */
