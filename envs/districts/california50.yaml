# The first 50 houses of CityLearn's California dataset (Alameda County, schema.json order; the
# first 25 are california25's) in winter: train on January, test on February; the heat pumps heat
# and cool (hvac in [-1, 1]). For metrics and cost against the district's size.
# Device sizes: the dataset holds no floor area, only each house's PV roof area (schema.json
# `pv.autosize_attributes.roof_area`), written here as `floor_area_m2`; PV and battery come from
# coordbench's floor-area rule (docs/districts.md, "Devices sized from the floor area"); the heat
# pumps are CityLearn's autosized ones, sized over the span of the periods.
name: california50
dataset: ca_alameda_county_neighborhood
comfort_band_c: [20.0, 24.0]
hvac_mode: both
heating_design_c: 3.3  # the dataset weather's 99.6 % dry-bulb (0.4 % of hours colder)
cooling_design_c: 25.6  # its 0.4 % dry-bulb
periods:
  train: {start: "01-02", days: 30}
  test: {start: "02-01", days: 28}
buildings:
  - {id: "102040", floor_area_m2: 113.0}
  - {id: "103125", floor_area_m2: 87.8}
  - {id: "103603", floor_area_m2: 226.0}
  - {id: "11487", floor_area_m2: 126.7}
  - {id: "119318", floor_area_m2: 235.4}
  - {id: "122940", floor_area_m2: 126.7}
  - {id: "123460", floor_area_m2: 126.7}
  - {id: "125351", floor_area_m2: 87.8}
  - {id: "135700", floor_area_m2: 116.8}
  - {id: "136749", floor_area_m2: 342.9}
  - {id: "139908", floor_area_m2: 175.5}
  - {id: "146210", floor_area_m2: 336.4}
  - {id: "149402", floor_area_m2: 175.5}
  - {id: "159251", floor_area_m2: 126.7}
  - {id: "163360", floor_area_m2: 91.9}
  - {id: "164698", floor_area_m2: 156.6}
  - {id: "16597", floor_area_m2: 102.7}
  - {id: "174340", floor_area_m2: 175.5}
  - {id: "174488", floor_area_m2: 156.6}
  - {id: "177474", floor_area_m2: 63.4}
  - {id: "185734", floor_area_m2: 156.6}
  - {id: "201841", floor_area_m2: 235.4}
  - {id: "210179", floor_area_m2: 156.6}
  - {id: "221347", floor_area_m2: 156.6}
  - {id: "230010", floor_area_m2: 285.8}
  - {id: "230680", floor_area_m2: 455.5}
  - {id: "231329", floor_area_m2: 63.4}
  - {id: "233158", floor_area_m2: 126.7}
  - {id: "249559", floor_area_m2: 126.7}
  - {id: "250074", floor_area_m2: 175.5}
  - {id: "250187", floor_area_m2: 226.0}
  - {id: "251607", floor_area_m2: 235.4}
  - {id: "255425", floor_area_m2: 128.0}
  - {id: "266469", floor_area_m2: 126.7}
  - {id: "268127", floor_area_m2: 156.6}
  - {id: "268480", floor_area_m2: 235.4}
  - {id: "276048", floor_area_m2: 126.7}
  - {id: "281598", floor_area_m2: 201.3}
  - {id: "285433", floor_area_m2: 126.7}
  - {id: "285517", floor_area_m2: 87.8}
  - {id: "289795", floor_area_m2: 205.5}
  - {id: "29185", floor_area_m2: 201.3}
  - {id: "292403", floor_area_m2: 91.9}
  - {id: "293364", floor_area_m2: 235.4}
  - {id: "30554", floor_area_m2: 126.7}
  - {id: "320787", floor_area_m2: 175.5}
  - {id: "322301", floor_area_m2: 205.5}
  - {id: "324449", floor_area_m2: 336.4}
  - {id: "32691", floor_area_m2: 175.5}
  - {id: "330722", floor_area_m2: 235.4}
