/* The per-triangle packing of pyrt/flatten.py on the device (pyrt/triangle_packing.py drives
 * these kernels): the same values, bit for bit, as flatten's numpy functions of the same names,
 * which the tests compare them with. Part of the BVH builder's program (before
 * kernels/bvh_build.cl, pyrt/bvh_device.py program_source: one program builds cold faster than
 * two); it shares no code with the render program. Built with CORNER_BLOCK, BLOCK_ROWS and
 * TRI_HAS_NORMALS from pyrt/flatten.py and pyrt/layout.py.
 *
 * positions: float32 x y z per vertex; vertices: the triangles' 3 vertex indices each. */

/* flatten.leaf_vertex_order, in three launches: leaf_vertices gathers the triangles' vertex
 * indices in leaf order (triangle t is old triangle order[t]) and each vertex's first use, the
 * smallest position 3 t + k where it occurs (first_use starts at 3 count: unused); first_uses
 * marks the positions that are their vertex's first use; after the host numbers the vertices
 * in that order, renumbered gives each corner its vertex's new number. */
__kernel void leaf_vertices(__global const int* vertices, __global const int* order, int count,
                            __global int* out, __global int* first_use) {
    int t = get_global_id(0);
    if (t >= count) return;
    int3 v = vload3(order[t], vertices);
    vstore3(v, t, out);
    int corner[3] = {v.x, v.y, v.z};
    /* a first use only ever decreases: where it is already below this position, the atomic
     * (a compare-and-swap loop on a CPU) is skipped, as for most of a vertex's ~6 uses */
    for (int k = 0; k < 3; k++)
        if (first_use[corner[k]] > 3 * t + k) atomic_min(first_use + corner[k], 3 * t + k);
}

__kernel void first_uses(__global const int* used, __global const int* first_use, int n,
                         __global uchar* first) {
    int j = get_global_id(0);
    if (j < n) first[j] = first_use[used[j]] == j;
}

__kernel void renumbered(__global const int* used, __global const int* new_number, int n,
                         __global int* out) {
    int j = get_global_id(0);
    if (j < n) out[j] = new_number[used[j]];
}

/* numpy's minimum and maximum: a NaN wins, and of two equal values (0 and -0) the second. */
inline float numpy_min(float a, float b) { return (a < b || isnan(a)) ? a : b; }
inline float numpy_max(float a, float b) { return (a > b || isnan(a)) ? a : b; }

/* flatten.triangle_bounds: each triangle's box, 3 floats of lo and of hi per triangle. */
__kernel void triangle_bounds(__global const float* positions, __global const int* vertices,
                              int count, __global float* lo, __global float* hi) {
    int t = get_global_id(0);
    if (t >= count) return;
    int3 v = 3 * vload3(t, vertices);
    for (int a = 0; a < 3; a++) {
        float x0 = positions[v.x + a], x1 = positions[v.y + a], x2 = positions[v.z + a];
        lo[3 * t + a] = numpy_min(numpy_min(x0, x1), x2);
        hi[3 * t + a] = numpy_max(numpy_max(x0, x1), x2);
    }
}

/* flatten.packed_triangles: triangle t's column of its block (kernels/scene.cl corner_row):
 * rows 3 k + axis its corners' coordinates, row 9 its info word, rows 10-12 its corner normals
 * (normals: one packed word per vertex) where the info has TRI_HAS_NORMALS, else 0; and its
 * record (info, the normals) in records. Items past the last triangle zero the last block's
 * padding (blocks * CORNER_BLOCK items in all). */
__kernel void corner_blocks(__global const float* positions, __global const int* vertices,
                            __global const int* info, __global const uint* normals, int count,
                            int blocks, __global uint* out, __global uint4* records) {
    int t = get_global_id(0);
    if (t >= blocks * CORNER_BLOCK) return;
    __global uint* column =
        out + (t / CORNER_BLOCK) * (BLOCK_ROWS * CORNER_BLOCK) + t % CORNER_BLOCK;
    if (t >= count) {
        for (int row = 0; row < BLOCK_ROWS; row++) column[row * CORNER_BLOCK] = 0u;
        return;
    }
    int3 v = vload3(t, vertices);
    int corner[3] = {v.x, v.y, v.z};
    for (int k = 0; k < 3; k++)
        for (int a = 0; a < 3; a++)
            column[(3 * k + a) * CORNER_BLOCK] = as_uint(positions[3 * corner[k] + a]);
    uint word = (uint)info[t];
    uint4 record = (uint4)(word, 0u, 0u, 0u);
    if (normals && (word & TRI_HAS_NORMALS)) {
        record.y = normals[v.x];
        record.z = normals[v.y];
        record.w = normals[v.z];
    }
    column[9 * CORNER_BLOCK] = record.x;
    column[10 * CORNER_BLOCK] = record.y;
    column[11 * CORNER_BLOCK] = record.z;
    column[12 * CORNER_BLOCK] = record.w;
    records[t] = record;
}
