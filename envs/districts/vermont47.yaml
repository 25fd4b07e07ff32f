# Every house of CityLearn's Vermont dataset (47): the SPEC's 25 (vermont25, in its order, with its
# sizes) first, then the other 22 in schema.json order. The dataset holds no floor area for those
# 22, only each house's PV roof area (schema.json `pv.autosize_attributes.roof_area`), written
# here as `floor_area_m2`; their PV and battery come from coordbench's floor-area rule
# (docs/districts.md, "Devices sized from the floor area"). Train on January, test on February.
name: vermont47
dataset: vt_chittenden_county_neighborhood
comfort_band_c: [20.0, 24.0]
periods:
  train: {start: "01-02", days: 30}
  test: {start: "02-01", days: 28}
buildings:
  - {id: "112208", floor_area_m2: 306.7, battery_kwh: 21.6, battery_kw: 21.6, pv_kw: 8.05}
  - {id: "147002", floor_area_m2: 202.2, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 4.84}
  - {id: "223581", floor_area_m2: 157.0, battery_kwh: 10.8, battery_kw: 10.8, pv_kw: 3.45}
  - {id: "199613", floor_area_m2: 306.7, battery_kwh: 16.2, battery_kw: 16.2, pv_kw: 8.05}
  - {id: "20199", floor_area_m2: 306.7, battery_kwh: 20.0, battery_kw: 20.0, pv_kw: 8.05}
  - {id: "216895", floor_area_m2: 113.4, battery_kwh: 13.2, battery_kw: 13.2, pv_kw: 2.11}
  - {id: "179247", floor_area_m2: 157.0, battery_kwh: 16.0, battery_kw: 16.0, pv_kw: 3.45}
  - {id: "245723", floor_area_m2: 157.0, battery_kwh: 21.0, battery_kw: 21.0, pv_kw: 3.45}
  - {id: "411001", floor_area_m2: 157.0, battery_kwh: 13.5, battery_kw: 13.5, pv_kw: 3.45}
  - {id: "319918", floor_area_m2: 113.4, battery_kwh: 13.2, battery_kw: 13.2, pv_kw: 2.11}
  - {id: "376570", floor_area_m2: 202.2, battery_kwh: 16.2, battery_kw: 16.2, pv_kw: 4.84}
  - {id: "408344", floor_area_m2: 202.2, battery_kwh: 20.0, battery_kw: 20.0, pv_kw: 4.84}
  - {id: "409896", floor_area_m2: 247.3, battery_kwh: 10.8, battery_kw: 10.8, pv_kw: 6.22}
  - {id: "247942", floor_area_m2: 202.2, battery_kwh: 10.0, battery_kw: 10.0, pv_kw: 4.84}
  - {id: "425540", floor_area_m2: 202.2, battery_kwh: 14.0, battery_kw: 14.0, pv_kw: 4.84}
  - {id: "4421", floor_area_m2: 247.3, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 6.22}
  - {id: "460412", floor_area_m2: 306.7, battery_kwh: 8.0, battery_kw: 8.0, pv_kw: 8.05}
  - {id: "467125", floor_area_m2: 202.2, battery_kwh: 14.8, battery_kw: 14.8, pv_kw: 4.84}
  - {id: "481052", floor_area_m2: 202.2, battery_kwh: 20.0, battery_kw: 20.0, pv_kw: 4.84}
  - {id: "485614", floor_area_m2: 82.2, battery_kwh: 24.5, battery_kw: 24.5, pv_kw: 1.15}
  - {id: "498771", floor_area_m2: 157.0, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 3.45}
  - {id: "525859", floor_area_m2: 113.4, battery_kwh: 10.0, battery_kw: 10.0, pv_kw: 2.11}
  - {id: "538628", floor_area_m2: 157.0, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 3.45}
  - {id: "76701", floor_area_m2: 113.4, battery_kwh: 10.5, battery_kw: 10.5, pv_kw: 2.11}
  - {id: "88386", floor_area_m2: 113.4, battery_kwh: 20.0, battery_kw: 20.0, pv_kw: 2.11}
  - {id: "116582", floor_area_m2: 201.3}
  - {id: "134804", floor_area_m2: 142.9}
  - {id: "156122", floor_area_m2: 235.4}
  - {id: "164087", floor_area_m2: 168.2}
  - {id: "230653", floor_area_m2: 126.7}
  - {id: "23587", floor_area_m2: 402.7}
  - {id: "283620", floor_area_m2: 156.6}
  - {id: "288697", floor_area_m2: 455.5}
  - {id: "343568", floor_area_m2: 63.4}
  - {id: "355180", floor_area_m2: 366.3}
  - {id: "373117", floor_area_m2: 285.8}
  - {id: "387179", floor_area_m2: 126.7}
  - {id: "391597", floor_area_m2: 113.0}
  - {id: "413928", floor_area_m2: 285.8}
  - {id: "420237", floor_area_m2: 168.2}
  - {id: "430942", floor_area_m2: 126.7}
  - {id: "450491", floor_area_m2: 180.1}
  - {id: "508889", floor_area_m2: 201.3}
  - {id: "546814", floor_area_m2: 91.9}
  - {id: "5634", floor_area_m2: 175.5}
  - {id: "75252", floor_area_m2: 402.7}
  - {id: "79194", floor_area_m2: 102.7}
