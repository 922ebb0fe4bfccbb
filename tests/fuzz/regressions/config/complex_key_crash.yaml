env:
 ? fov: 1.0
: 30}
pdden_dummy: 1}
