// One triangle over the screen at the far plane. The view ray through a far-plane point, scaled by
// its homogeneous w, is linear across the screen, so it is interpolated instead of unprojected per pixel.
out vec3 v_ray;
void main() {
    vec2 ndc = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2) * 2.0 - 1.0;
    vec4 far = u_inverse_view_projection * vec4(ndc, 1.0, 1.0);
    v_ray = far.xyz - u_eye * far.w;
    gl_Position = vec4(ndc, 1.0, 1.0);
}
