import json,glob,os
import sys
O=sys.argv[1] if len(sys.argv) > 1 else 'runs/twin-study'
def w(c,phase,key):
    for p in c['phases']:
        if p['name']==phase: return p['worst_joint'][key]
def rep(d): return json.load(open(d+'/report.json'))
print('| law | run | D (µs) | kept | stalls | safe stops | before: median e ×, median Δτ × (twin) | after: median e ×, Δτ × (twin) | post-fault peak RT / twin mrad (×) | before vs zero-delay e ×, Δτ × |')
print('|---|---|---|---|---|---|---|---|---|---|')
for law in ['s-tsmc2','baseline']:
    for i in (1,2,3):
        d=f'{O}/rt-{law}-{i}'
        if not os.path.exists(d+'/compare.json'): continue
        r=rep(d); c=json.load(open(d+'/compare.json')); z=json.load(open(d+'/compare-zero-delay.json'))
        x=r['tracking']['excluded_cycles']; dl=r['deadline']
        f=lambda v: '%.2f'%v if v is not None else '–'
        pk=c['post_fault_peak_rad']
        print(f"| {law} | {i} | {r['twin']['apply_delay_us']} | {100*(1-x['share']):.0f} % | {dl['stalls']['count']} | {dl['safe_stops']} | "
              f"{f(w(c,'before_fault','median_abs_e_rad')['ratio'])}, {f(w(c,'before_fault','median_abs_dtau_nm')['ratio'])} | "
              f"{f(w(c,'after_fault','median_abs_e_rad')['ratio'])}, {f(w(c,'after_fault','median_abs_dtau_nm')['ratio'])} | "
              f"{pk['b']*1e3:.3f} / {pk['a']*1e3:.3f} ({f(pk['ratio'])}) | "
              f"{f(w(z,'before_fault','median_abs_e_rad')['ratio'])}, {f(w(z,'before_fault','median_abs_dtau_nm')['ratio'])} |")
print()
print('| law | D (µs) | median max_j e before (mrad) | × | median max_j Δτ before (N·m) | × | post-fault peak (mrad) | × |')
print('|---|---|---|---|---|---|---|---|')
for law in ['baseline','s-tsmc1','s-tsmc2']:
    for D in (100,200,500):
        p=f'{O}/delay-{law}-{D}.cmp.json'
        if not os.path.exists(p): continue
        c=json.load(open(p)); e=w(c,'before_fault','median_abs_e_rad'); t=w(c,'before_fault','median_abs_dtau_nm'); pk=c['post_fault_peak_rad']
        if D==100: print(f"| {law} | 0 | {e['a']*1e3:.4f} | 1 | {t['a']:.1f} | 1 | {pk['a']*1e3:.3f} | 1 |")
        print(f"| {law} | {D} | {e['b']*1e3:.4f} | {e['ratio']:.2f} | {t['b']:.1f} | {t['ratio']:.2f} | {pk['b']*1e3:.3f} | {pk['ratio']:.2f} |")
