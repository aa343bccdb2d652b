/* The scene as the kernels see it: the flattened arrays uploaded by pyrt/flatten.py. */

/* The BVH's width is chosen per scene by pyrt/bvh.py (pyrt/flatten.py defines it). */
#ifndef BVH_WIDTH
#define BVH_WIDTH 4
#endif
#if BVH_WIDTH == 4
typedef BVHNode4 BVHNode;
#elif BVH_WIDTH == 8
typedef BVHNode8 BVHNode;
#else
#error "BVH_WIDTH must be 4 or 8"
#endif

typedef struct SceneData {
    __global const Shape* shapes;
    __global const float* corners;   /* BLOCK_ROWS per triangle, in blocks: corner_row */
    __global const float* uvs;       /* 6 per triangle (its corners' u, v), where TRI_HAS_UVS */
    __global const BVHNode* nodes;
    __global const int* primitive_index; /* BVH leaf order -> primitive id */
    __global const Material* materials;
    __global const Light* lights;
    __global const float* alias_probability;
    __global const int* alias_index;
    int shape_count;
    int light_count;
    float3 background;
    float scene_radius;
} SceneData;

#ifndef CORNER_BLOCK
#define CORNER_BLOCK 8
#endif
#ifndef BLOCK_ROWS
#define BLOCK_ROWS 13
#endif

/* Triangles are stored in blocks of CORNER_BLOCK (pyrt/flatten.py triangle_blocks), row by row:
 * row 3 k + axis of a block holds that coordinate of corner k of its triangles, so that the
 * triangles of a leaf are tested with vector loads; rows 9 to 12 hold their shading records
 * (pyrt/layout.py TRIANGLE: info, then the three packed corner normals) as bit patterns. Row
 * `row` of triangle t, whose next entries are CORNER_BLOCK apart: */
inline __global const float* corner_row(const SceneData* s, int t, int row) {
    return s->corners + (t / CORNER_BLOCK) * (BLOCK_ROWS * CORNER_BLOCK) + row * CORNER_BLOCK +
           t % CORNER_BLOCK;
}

/* Bytes from the start of triangle first's block to the end of the corners of triangle last's:
 * what a leaf's test reads. */
inline int corner_span(int first, int last) {
    int blocks = last / CORNER_BLOCK - first / CORNER_BLOCK;
    return 4 * CORNER_BLOCK * (BLOCK_ROWS * blocks + 9);
}

/* Corner k (0-2) of triangle t. */
inline float3 triangle_corner(const SceneData* s, int t, int k) {
    __global const float* x = corner_row(s, t, 3 * k);
    return (float3)(x[0], x[CORNER_BLOCK], x[2 * CORNER_BLOCK]);
}

/* The shading record of triangle t: its info word, and corner k's packed normal. */
inline int triangle_info(const SceneData* s, int t) { return as_int(*corner_row(s, t, 9)); }
inline uint triangle_normal(const SceneData* s, int t, int k) {
    return as_uint(*corner_row(s, t, 10 + k));
}

/* Fill in the surface description of a hit found by the traversal. */
inline Surface surface_at(const SceneData* scene, Ray ray, Hit hit) {
    Surface sf;
    sf.p = ray.origin + hit.t * ray.dir;
    if (hit.primitive < scene->shape_count) {
        __global const Shape* s = &scene->shapes[hit.primitive];
        sf.material = s->material;
        sf.light = s->light;
        if (s->type == SHAPE_SPHERE) {
            float3 c = V3(s->center);
            sf.ng = normalize(sf.p - c);
            /* re-project onto the sphere: removes the error of the quadratic's root */
            sf.p = c + s->radius * sf.ng;
#ifdef HAS_ANISOTROPY
            sf.dpdu = (float3)(-sf.ng.y, sf.ng.x, 0.0f); /* along u = phi / (2 pi): around world z */
#endif
        } else {
            sf.ng = V3(s->normal);
            float3 c = V3(s->center);
            sf.p -= dot(sf.p - c, sf.ng) * sf.ng; /* re-project onto the plane */
#ifdef HAS_ANISOTROPY
            sf.dpdu = V3(s->axis_u);
#endif
        }
        sf.ns = sf.ng;
    } else {
        int t = hit.primitive - scene->shape_count;
        int info = triangle_info(scene, t);
        int index = info & TRI_INDEX_MASK;
        bool emissive = (info & TRI_EMISSIVE) != 0;
        sf.light = emissive ? index : -1;
        sf.material = emissive ? scene->lights[index].material : index;
        float3 p0 = triangle_corner(scene, t, 0);
        float3 p1 = triangle_corner(scene, t, 1);
        float3 p2 = triangle_corner(scene, t, 2);
        float b1 = hit.u, b2 = hit.v, b0 = 1.0f - b1 - b2;
        sf.p = b0 * p0 + b1 * p1 + b2 * p2;
        sf.ng = normalize(cross(p1 - p0, p2 - p0));
        sf.ns = sf.ng;
        if (info & TRI_HAS_NORMALS) {
            float3 n = b0 * octahedral_decode(triangle_normal(scene, t, 0)) +
                       b1 * octahedral_decode(triangle_normal(scene, t, 1)) +
                       b2 * octahedral_decode(triangle_normal(scene, t, 2));
            float len = length(n);
            if (len > 0.0f) {
                n /= len;
                /* keep the shading normal in the geometric normal's hemisphere (no black seams) */
                sf.ns = dot(n, sf.ng) >= 0.0f ? n : -n;
            }
        }
#ifdef HAS_ANISOTROPY
        /* without uvs: world x, projected onto the tangent plane when the frame is built */
        sf.dpdu = (float3)(1.0f, 0.0f, 0.0f);
        if (info & TRI_HAS_UVS) {
            float2 uv0 = vload2(3 * t, scene->uvs);
            sf.dpdu = triangle_dpdu(p1 - p0, p2 - p0, vload2(3 * t + 1, scene->uvs) - uv0,
                                    vload2(3 * t + 2, scene->uvs) - uv0, sf.dpdu);
        }
#endif
    }
    return sf;
}

/* Kernel arguments that carry the scene, in the order pyrt/device.py passes them. */
#define SCENE_ARGS                                                                              \
    __global const Shape *shapes, __global const float *corners, __global const float *uvs,     \
        __global const BVHNode *nodes, __global const int *primitive_index,                     \
        __global const Material *materials, __global const Light *lights,                       \
        __global const float *alias_probability, __global const int *alias_index,               \
        int shape_count, int light_count, float4 background_radius

#define SCENE_INIT                                                                              \
    SceneData scene;                                                                            \
    scene.shapes = shapes;                                                                      \
    scene.corners = corners;                                                                    \
    scene.uvs = uvs;                                                                            \
    scene.nodes = nodes;                                                                        \
    scene.primitive_index = primitive_index;                                                    \
    scene.materials = materials;                                                                \
    scene.lights = lights;                                                                      \
    scene.alias_probability = alias_probability;                                                \
    scene.alias_index = alias_index;                                                            \
    scene.shape_count = shape_count;                                                            \
    scene.light_count = light_count;                                                            \
    scene.background = background_radius.xyz;                                                  \
    scene.scene_radius = background_radius.w
