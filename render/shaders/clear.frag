// The window's samples start transparent black: drawn with the ground's depth, in place of a clear.
out vec4 frag;
void main() {
    frag = vec4(0.0);
}
