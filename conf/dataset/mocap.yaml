# The motion-capture benchmark of `python -m eetorch.synth --config-name synth_mocap out=data/mocap`
# (data/mocap/{dev,test}/<name>/; tags split, tag, clip ... from synth.json and suite.json):
#   python -m eetorch.run -m +dataset=mocap space=ee particles=25,100 seed=0,1,2
#   python -m eetorch.run -m +dataset=mocap dataset.include=["dev/*"] ...   # the dev split only
# then: python -m eetorch.report outputs/multirun/<date> (groups by split and tag).
root: data/mocap
include: ["*"]
