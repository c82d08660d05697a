"""GLSL 3.30 sources of the renderer: skinned meshes, instanced overlays, lines, and image passes.

Skinning happens in the vertex shader: each vertex carries up to eight
(joint, weight) pairs and the skeleton's skinning transforms live in a float
texture, three texels (the top three matrix rows) per joint, so any joint
count fits. ``p' = sum_k w_k S[j_k] p``: the linear blend UsdSkel computes.
"""

from __future__ import annotations

SKINNING = """
uniform sampler2D u_palette;
in vec3 in_pos;
in ivec4 in_j0;
in ivec4 in_j1;
in vec4 in_w0;
in vec4 in_w1;

mat4 joint_xf(int j) {
    vec4 r0 = texelFetch(u_palette, ivec2(0, j), 0);
    vec4 r1 = texelFetch(u_palette, ivec2(1, j), 0);
    vec4 r2 = texelFetch(u_palette, ivec2(2, j), 0);
    return transpose(mat4(r0, r1, r2, vec4(0.0, 0.0, 0.0, 1.0)));
}

mat4 skin_matrix() {
    mat4 m = mat4(0.0);
    for (int k = 0; k < 4; ++k) {
        if (in_w0[k] != 0.0) m += in_w0[k] * joint_xf(in_j0[k]);
        if (in_w1[k] != 0.0) m += in_w1[k] * joint_xf(in_j1[k]);
    }
    return m;
}
"""

SRGB = """
uniform bool u_srgb;

vec4 encode(vec4 c) {
    if (!u_srgb) return c;
    vec3 x = clamp(c.rgb, 0.0, 1.0);
    return vec4(mix(12.92 * x, 1.055 * pow(x, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, x)), c.a);
}
"""

MESH_VERTEX = "#version 330\n" + SKINNING + """
uniform mat4 u_view_proj;
uniform mat4 u_model;
in vec3 in_nrm;
in vec3 in_col;
out vec3 v_pos;
out vec3 v_nrm;
out vec3 v_col;

void main() {
    mat4 m = skin_matrix();
    vec4 world = u_model * vec4((m * vec4(in_pos, 1.0)).xyz, 1.0);
    v_pos = world.xyz;
    v_nrm = mat3(u_model) * (mat3(m) * in_nrm);
    v_col = in_col;
    gl_Position = u_view_proj * world;
}
"""

FEEDBACK_VERTEX = "#version 330\n" + SKINNING + """
uniform mat4 u_model;
out vec3 out_world;

void main() {
    mat4 m = skin_matrix();
    out_world = (u_model * vec4((m * vec4(in_pos, 1.0)).xyz, 1.0)).xyz;
}
"""

LIT_FRAGMENT = "#version 330\n" + SRGB + """
uniform vec3 u_key_dir;
uniform vec3 u_fill_dir;
uniform vec3 u_up;
uniform vec3 u_eye;
uniform vec4 u_tint;
uniform float u_alpha;
in vec3 v_pos;
in vec3 v_nrm;
in vec3 v_col;
out vec4 f_color;

void main() {
    vec3 n = normalize(v_nrm);
    if (!gl_FrontFacing) n = -n;
    vec3 view = normalize(u_eye - v_pos);
    float key = max(dot(n, u_key_dir), 0.0);
    float fill = max(dot(n, u_fill_dir), 0.0);
    float hemi = 0.5 + 0.5 * dot(n, u_up);
    vec3 ambient = mix(vec3(0.05, 0.045, 0.04), vec3(0.16, 0.17, 0.20), hemi);
    float spec = pow(max(dot(n, normalize(u_key_dir + view)), 0.0), 32.0) * 0.08;
    vec3 c = v_col * (ambient + 0.9 * key + 0.25 * fill) + spec;
    f_color = encode(vec4(mix(c, u_tint.rgb, u_tint.a), u_alpha));
}
"""

ON_TOP = """
uniform bool u_on_top;

vec4 on_top(vec4 clip) {
    // squeeze the depth into the front 0.1 % of the range: drawn over the meshes, still depth-sorted
    if (u_on_top) clip.z = -clip.w + 0.001 * (clip.z + clip.w);
    return clip;
}
"""

INSTANCE_VERTEX = "#version 330\n" + ON_TOP + """
uniform mat4 u_view_proj;
in vec3 in_pos;
in vec3 in_nrm;
in mat4 i_model;
in vec4 i_color;
out vec3 v_nrm;
out vec4 v_col;

void main() {
    v_nrm = transpose(inverse(mat3(i_model))) * in_nrm;
    v_col = i_color;
    gl_Position = on_top(u_view_proj * i_model * vec4(in_pos, 1.0));
}
"""

INSTANCE_FRAGMENT = "#version 330\n" + SRGB + """
uniform vec3 u_key_dir;
in vec3 v_nrm;
in vec4 v_col;
out vec4 f_color;

void main() {
    vec3 n = normalize(v_nrm);
    if (!gl_FrontFacing) n = -n;
    float key = max(dot(n, u_key_dir), 0.0);
    f_color = encode(vec4(v_col.rgb * (0.45 + 0.6 * key), v_col.a));
}
"""

LINE_VERTEX = "#version 330\n" + ON_TOP + """
uniform mat4 u_view_proj;
in vec3 in_pos;
in vec4 in_col;
out vec3 v_pos;
out vec4 v_col;

void main() {
    v_pos = in_pos;
    v_col = in_col;
    gl_Position = on_top(u_view_proj * vec4(in_pos, 1.0));
}
"""

LINE_FRAGMENT = "#version 330\n" + SRGB + """
uniform vec3 u_fade_centre;
uniform float u_fade_radius;
in vec3 v_pos;
in vec4 v_col;
out vec4 f_color;

void main() {
    float fade = u_fade_radius > 0.0 ? 1.0 - smoothstep(0.5 * u_fade_radius, u_fade_radius,
                                                        length(v_pos - u_fade_centre)) : 1.0;
    f_color = encode(vec4(v_col.rgb, v_col.a * fade));
}
"""
