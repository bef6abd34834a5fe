"""Probe: the robot's heading from the photo alone, by its silhouette.

For each unseen-style scene: the robot's true box (truth.json, standing in for the detector's),
and for every yaw on a 2° grid (a half turn: the body box is symmetric) the ground position
whose projected body box (robot.toml) best matches that box; each candidate scored by the IoU of
the box's projected hull with a mask of the pixels inside the box that differ from the floor
around it (Lab, chroma or lightness beyond robust bounds, darker allowed for shadows). Prints
per scene the true and chosen yaw and the error, and the median. Needs opencv-python, numpy.
An experiment, not part of the pipeline: on 25 Dec 2026 it gave median 0.12 rad, p90 0.51,
against median 0.22, p90 0.33 for assuming the robot faces away from the camera (the scenes turn
it by up to ±20°): better in the middle, far worse in the tail (wrong masks on laikago and wood,
the Husky's tape-measured box 15–40 px off its picture), so it was not built in
(VIDEO_AND_DETECTION.md, "Start heading").

    python3 host-planner/scripts/unseen/photo_heading_probe.py [SCENE_PREFIX_TO_SAVE_MASK]
"""
import json, math, glob, os, sys, tomllib
import numpy as np, cv2
def wrap(a): return (a+math.pi)%(2*math.pi)-math.pi
def half(d):
    d=wrap(d); return d-math.pi if d>math.pi/2 else (d+math.pi if d<-math.pi/2 else d)
def cam(ct):
    i=ct['intrinsics']; m=ct['mount']
    K=np.array([[i['fx'],0,i['cx']],[0,i['fy'],i['cy']],[0,0,1.0]])
    p=math.radians(m['pitch_deg']); r=math.radians(m['roll_deg'])
    sp,cp=math.sin(p),math.cos(p)
    R0=np.array([[0,-sp,cp],[-1,0,0],[0,-cp,-sp]])
    Rz=np.array([[math.cos(r),-math.sin(r),0],[math.sin(r),math.cos(r),0],[0,0,1]])
    R=R0@Rz; t=np.array([0,0,m['height_m']])
    return K,R,t
def proj(K,R,t,X):
    Xc=(X-t)@R  # R^T (X-t) for row vectors
    uv=(Xc@K.T); return uv[:,:2]/uv[:,2:3]
def corners(x,y,th,L,W,H,b=0.0):
    c,s=math.cos(th),math.sin(th); out=[]
    for dx in (-L/2,L/2):
        for dy in (-W/2,W/2):
            for z in (b,H):
                out.append([x+c*dx-s*dy,y+s*dx+c*dy,z])
    return np.array(out)
def bbox_of(uv): return np.array([uv[:,0].min(),uv[:,1].min(),uv[:,0].max(),uv[:,1].max()])
def ground_of_pixel(K,R,t,u,v):
    d=R@np.linalg.solve(K,np.array([u,v,1.0])); s=-t[2]/d[2]; p=t+s*d; return p[0],p[1]
def fit_xy(K,R,t,B,th,L,W,H,b):
    x,y=ground_of_pixel(K,R,t,(B[0]+B[2])/2,B[3]); x+=L/2*0.5
    for it in range(15):
        r=bbox_of(proj(K,R,t,corners(x,y,th,L,W,H,b)))-B
        J=np.zeros((4,2)); e=1e-4
        for j,(dx,dy) in enumerate(((e,0),(0,e))):
            J[:,j]=(bbox_of(proj(K,R,t,corners(x+dx,y+dy,th,L,W,H,b)))-B-r)/e
        step=np.linalg.lstsq(J,-r,rcond=None)[0]; x+=step[0]; y+=step[1]
        if np.abs(step).max()<1e-5: break
    r=bbox_of(proj(K,R,t,corners(x,y,th,L,W,H,b)))-B
    return x,y,np.sqrt((r**2).mean())
def mask_of(img,B,ring=(4,16)):
    h,w=img.shape[:2]; x0,y0,x1,y1=[int(round(v)) for v in B]
    X0,Y0,X1,Y1=max(0,x0-ring[1]),max(0,y0-ring[1]),min(w,x1+ring[1]),min(h,y1+ring[1])
    crop=img[Y0:Y1,X0:X1].astype(np.float32)
    lab=cv2.cvtColor(crop.astype(np.uint8),cv2.COLOR_BGR2LAB).astype(np.float32)
    yy,xx=np.mgrid[Y0:Y1,X0:X1]
    inside=(xx>=x0)&(xx<x1)&(yy>=y0)&(yy<y1)
    outer=~((xx>=x0-ring[0])&(xx<x1+ring[0])&(yy>=y0-ring[0])&(yy<y1+ring[0]))
    floor=lab[outer]
    # chroma-only distance (a,b) with lightness allowed to drop (shadow) ; robust floor stats
    med=np.median(floor,0); mad=np.median(np.abs(floor-med),0)*1.4826+2.0
    d_ab=np.sqrt((((lab[...,1:]-med[1:])/mad[1:])**2).sum(-1))
    dl=(lab[...,0]-med[0])/mad[0]
    robot=((d_ab>4)|(dl>4)|(dl<-12))&inside
    return robot,(X0,Y0,X1,Y1)
def score(robot,box,K,R,t,x,y,th,L,W,H,b):
    X0,Y0,X1,Y1=box
    uv=proj(K,R,t,corners(x,y,th,L,W,H,b))
    hull=cv2.convexHull(uv.astype(np.float32)).reshape(-1,2)
    pm=np.zeros(robot.shape,np.uint8)
    cv2.fillPoly(pm,[np.round((hull-[X0,Y0])*4).astype(np.int32)],1,shift=2)
    pm=pm.astype(bool)
    inter=(pm&robot).sum(); uni=(pm|robot).sum()
    return inter/max(uni,1)
res=[]
for d in sorted(glob.glob(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'eval', 'unseen-scenes', 's*'))):
    n=os.path.basename(d)
    tr=json.load(open(d+'/truth.json')); ct=tomllib.load(open(d+'/camera.toml','rb')); rt=tomllib.load(open(d+'/robot.toml','rb'))
    K,R,t=cam(ct); bd=rt['body']; L,W,H,b=bd['length_m'],bd['width_m'],bd['height_m'],bd.get('base_height_m',0.0)
    img=cv2.imread(glob.glob(d+'/scene.*')[0]); B=np.array(tr['robot']['bbox_px'],float)
    robot,box=mask_of(img,B)
    best=None; rows=[]
    for th in np.radians(np.arange(-90,90,2.0)):
        x,y,rb=fit_xy(K,R,t,B,th,L,W,H,b)
        s=score(robot,box,K,R,t,x,y,th,L,W,H,b)
        rows.append((th,s,rb))
        if best is None or s>best[1]: best=(th,s,rb,x,y)
    ty=tr['robot']['yaw_rad']
    err=abs(half(best[0]-ty))
    res.append(err)
    print(f"{n:26s} true={ty:+.3f} est={best[0]:+.3f} iou={best[1]:.2f} err={err:.3f} bbox_rms={best[2]:.1f}")
    if len(sys.argv)>1 and n.startswith(sys.argv[1]):
        X0,Y0,X1,Y1=box; vis=img[Y0:Y1,X0:X1].copy(); vis[robot]=(vis[robot]*0.4+np.array([0,0,255])*0.6).astype(np.uint8)
        cv2.imwrite('/tmp/mask_%s.png'%n, cv2.resize(vis,None,fx=2,fy=2))
print('median',np.median(res),'p90',np.percentile(res,90),'mean',np.mean(res))
