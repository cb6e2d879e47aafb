// One patch vertex per droplet: centre and radius, and its index (for the cascade).
layout(location = 0) in vec4 in_droplet;   // xyz centre, w radius
layout(location = 1) in uint in_id;
out vec4 v_droplet;
flat out uint v_id;
void main() { v_droplet = in_droplet; v_id = in_id; }
