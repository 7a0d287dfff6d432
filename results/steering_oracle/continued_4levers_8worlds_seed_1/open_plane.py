import json
import sys
sys.path.insert(0, 'scripts')
import steering_oracle as s  # noqa: E402
D = 'results/steering_oracle/continued_4levers_8worlds_seed_1'
v = json.load(open(f'{D}/result.json'))['choices']['best']['values']
rows = {}
for scene in ('open_x', 'corridor'):
    for engine in ('mujoco', 'pybullet'):
        trial = s.corridor(engine, 500, scene)
        rows[f'{scene} {engine}'] = {
            'steered': s.simulate(s.Job(v, trial)).fitness,
            'open_loop': s.simulate(s.Job(dict(v, k_e=0.0, k_psi=0.0), trial)).fitness}
json.dump({'command': 'python (results/steering_oracle/continued_4levers_8worlds_seed_1/'
           'open_plane.py)', 'what': 'the best candidate, nominal world, 20 s: steered by the '
           'oracle and with its gains at 0, on open_x (no walls; the offset still measured from '
           "the corridor's centre line) and in the corridor", 'fitness': rows},
          open(f'{D}/open_plane.json', 'w'), indent=2)
print(rows)
