// One patch vertex per droplet: centre and radius, passed through.
layout(location = 0) in vec4 in_droplet;   // xyz centre, w radius
out vec4 v_droplet;
void main() { v_droplet = in_droplet; }
