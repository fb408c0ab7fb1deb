# The shared Newton simulator (ugm.sim). Its cloth, contact and camera settings arrive with the
# simulator issue; the garment stage does not read this group.
{}
