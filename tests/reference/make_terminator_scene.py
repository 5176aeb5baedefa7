#!/usr/bin/env python3
"""Writes scenes/lowpoly.gltf: a coarse smooth-shaded sphere (8 rings x 12 segments, vertex normals) on a
ground quad, lit by a low directional lamp (KHR_lights_punctual, 1500 lux), for the shadow terminator:
the smooth normals light the facets near the terminator that the flat facets would shadow. Lambert
materials (specularFactor 0), one camera. python3 only.

usage: make_terminator_scene.py SCENES_DIR
"""
import os
import json, math, struct, base64, sys
rings, segs = 8, 12
pos=[]; nrm=[]; idx=[]
R=1.0; C=(0,1,0)
for r in range(rings+1):
    th=math.pi*r/rings
    for s in range(segs+1):
        ph=2*math.pi*s/segs
        n=(math.sin(th)*math.cos(ph), math.cos(th), math.sin(th)*math.sin(ph))
        pos.append((C[0]+R*n[0],C[1]+R*n[1],C[2]+R*n[2])); nrm.append(n)
for r in range(rings):
    for s in range(segs):
        a=r*(segs+1)+s; b=a+segs+1
        idx += [a,a+1,b, a+1,b+1,b]
# ground
g0=len(pos)
for (x,z) in ((-6,-6),(6,-6),(6,6),(-6,6)):
    pos.append((x,0,z)); nrm.append((0,1,0))
gidx=[g0,g0+2,g0+1, g0,g0+3,g0+2]
pb=b''.join(struct.pack('<3f',*p) for p in pos); nb=b''.join(struct.pack('<3f',*n) for n in nrm)
ib=struct.pack('<%dI'%len(idx),*idx); gb=struct.pack('<6I',*gidx)
buf=pb+nb+ib+gb
views=[{"buffer":0,"byteOffset":0,"byteLength":len(pb)},{"buffer":0,"byteOffset":len(pb),"byteLength":len(nb)},
 {"buffer":0,"byteOffset":len(pb)+len(nb),"byteLength":len(ib)},{"buffer":0,"byteOffset":len(pb)+len(nb)+len(ib),"byteLength":len(gb)}]
mn=[min(p[i] for p in pos) for i in range(3)]; mx=[max(p[i] for p in pos) for i in range(3)]
acc=[{"bufferView":0,"componentType":5126,"count":len(pos),"type":"VEC3","min":mn,"max":mx},
     {"bufferView":1,"componentType":5126,"count":len(nrm),"type":"VEC3"},
     {"bufferView":2,"componentType":5125,"count":len(idx),"type":"SCALAR"},
     {"bufferView":3,"componentType":5125,"count":6,"type":"SCALAR"}]
mat=lambda c:{"pbrMetallicRoughness":{"baseColorFactor":c+[1],"metallicFactor":0,"roughnessFactor":1},"extensions":{"KHR_materials_specular":{"specularFactor":0}}}
sun_dir=[-0.9, -0.25, -0.3]; n=math.sqrt(sum(x*x for x in sun_dir)); d=[x/n for x in sun_dir]
z=[0,0,-1]; ax=[z[1]*d[2]-z[2]*d[1], z[2]*d[0]-z[0]*d[2], z[0]*d[1]-z[1]*d[0]]; an=math.acos(sum(a*b for a,b in zip(z,d))); al=math.sqrt(sum(a*a for a in ax))
q=[ax[0]/al*math.sin(an/2), ax[1]/al*math.sin(an/2), ax[2]/al*math.sin(an/2), math.cos(an/2)]
# camera looking at the sphere from the front-right
cam={"translation":[0.5,1.6,4.2]}
def look(f,t):
    dd=[b-a for a,b in zip(f,t)]; nn=math.sqrt(sum(x*x for x in dd)); dd=[x/nn for x in dd]
    zz=[-x for x in dd]; r=[dd[1]*0-dd[2]*1, dd[2]*0-dd[0]*0, dd[0]*1-dd[1]*0]; rn=math.sqrt(sum(x*x for x in r)); r=[x/rn for x in r]
    u=[zz[1]*r[2]-zz[2]*r[1], zz[2]*r[0]-zz[0]*r[2], zz[0]*r[1]-zz[1]*r[0]]
    m00,m11,m22=r[0],u[1],zz[2]; tr=m00+m11+m22; s=math.sqrt(tr+1)*2
    return [(u[2]-zz[1])/s,(zz[0]-r[2])/s,(r[1]-u[0])/s,0.25*s]
cam["rotation"]=look([0.5,1.6,4.2],[0,0.9,0]); cam["camera"]=0
j={"asset":{"version":"2.0"},"extensionsUsed":["KHR_materials_specular","KHR_lights_punctual"],"scene":0,"scenes":[{"nodes":[0,1,2,3]}],
 "nodes":[{"mesh":0},{"mesh":1},cam,{"rotation":q,"extensions":{"KHR_lights_punctual":{"light":0}}}],
 "cameras":[{"type":"perspective","perspective":{"yfov":0.8,"znear":0.01}}],
 "extensions":{"KHR_lights_punctual":{"lights":[{"type":"directional","intensity":1500.0}]}},
 "meshes":[{"primitives":[{"attributes":{"POSITION":0,"NORMAL":1},"indices":2,"material":0}]},{"primitives":[{"attributes":{"POSITION":0,"NORMAL":1},"indices":3,"material":1}]}],
 "materials":[mat([0.7,0.6,0.2]),mat([0.45,0.45,0.4])],
 "buffers":[{"byteLength":len(buf),"uri":"data:application/octet-stream;base64,"+base64.b64encode(buf).decode()}],"bufferViews":views,"accessors":acc}
open(os.path.join(sys.argv[1], 'lowpoly.gltf'), 'w').write(json.dumps(j))
