// The opaque scene as the droplet passes see it: its depth (what droplets must be in front
// of) and its colour (what local_env = screen traces refracted and reflected rays against).
uniform sampler2D u_opaque_depth;
uniform sampler2D u_opaque_color;
