# @package _global_
# The paper's scale, for a GPU: it used 500 tops, 600 trousers and 600 dresses (CLOTH3D);
# here 500 garments of the chosen category, of which 50 are held out.
data:
  garments:
    train: 425
    val: 25
    test: 50
