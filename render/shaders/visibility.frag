// The triangle's index + 1 in 23 bits of RGB, and the side seen in the top bit of blue.
out vec4 frag;
void main() {
    int id = gl_PrimitiveID + 1;
    float side = gl_FrontFacing ? 128.0 : 0.0;
    frag = vec4(float(id & 255), float((id >> 8) & 255), float((id >> 16) & 127) + side, 255.0) / 255.0;
}
