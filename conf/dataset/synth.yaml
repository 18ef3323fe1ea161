# The synthetic benchmark suite of `python -m eetorch.synth out=data/synth` (320x240 versions):
#   python -m eetorch.run -m +dataset=synth space=ee,fp particles=25,100 seed=0,1,2
# Relative roots resolve against the directory you launch from; override with dataset.root=DIR.
root: data/synth
include: ["*_320x240"]
