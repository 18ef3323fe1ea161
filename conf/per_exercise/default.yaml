# Tracking settings of one exercise, merged over the exercise command's configuration for a session
# of that exercise, under the command line's own (a key you set keeps your value; eetorch.exercise.settings). A wave's
# forearm swings faster than the elbow's prior and the smoother's acceleration let it: on the dev
# waves (cmu_13_26, 4 sessions; sequences / videos) these match 0 -> 6 / 1 -> 5 of 12 repetitions,
# off by more than one 4 -> 2 / 4 -> 2 of 4, none exact yet (docs/exercise.md, *The dev waves
# tracked*); no other exercise changes.
# Included by conf/exercise.yaml and conf/exercise_live.yaml as per_exercise.NAME.
waving:
  energy: {prior: {sigma: {elbow: 0.3}}}
  smoother: {sigma: {elbow: 0.4}}
