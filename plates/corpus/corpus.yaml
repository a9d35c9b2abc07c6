plates:
  en01:
    language: en
    title: Lift
    lines:
      - Press the button for the lift
      - Doors close after a minute
      - Stand clear of the doors
      - In a fire use the stairs
  en02:
    language: en
    title: Restroom
    lines:
      - Accessible toilet on the right
      - Pull the red cord for assistance
      - Baby changing table inside
      - Please wash your hands well
  en03:
    language: en
    title: Emergency exit
    lines:
      - Fire exit keep door shut
      - Push the bar to open door
      - Meet in the car park outside
      - Do not use the lift in a fire
  en04:
    language: en
    title: Medicine
    lines:
      - Take two tablets every morning
      - Swallow with a glass of water
      - Do not exceed the stated dose
      - Keep out of the reach of children
  en05:
    language: en
    title: Kitchen
    lines:
      - Hot surface do not touch
      - Turn the dial to set the heat
      - Unplug the kettle after use
      - Clean the oven when it is cold
  en06:
    language: en
    title: Ticket machine
    lines:
      - Select your destination first
      - Insert coins or tap your card
      - Take your ticket and change
      - Ask staff if you need help
  en07:
    language: en
    title: Hotel room
    lines:
      - Room twelve is upstairs
      - Insert the key card to open it
      - Breakfast is served until ten
      - Dial zero for the front desk
  en08:
    language: en
    title: Museum
    lines:
      - Please touch models gently
      - The audio guide is free
      - The gift shop is by the door
      - No food or drink in here
  en09:
    language: en
    title: Bus stop
    lines:
      - Buses stop here every ten minutes
      - Route four to the hospital
      - Press the bell before your stop
      - Priority seats at the front
  en10:
    language: en
    title: Pharmacy
    lines:
      - Collect prescriptions here
      - Wait to be called forward
      - Opening hours nine until six
      - Ask the pharmacist for advice
  zh01:
    language: zh
    title: 电梯
    lines:
      - 请按下按钮呼叫电梯并等候
      - 电梯门将在十秒后关闭
      - 发生火灾时请不要乘坐电梯
      - 请从楼梯通道迅速疏散
  zh02:
    language: zh
    title: 洗手间
    lines:
      - 无障碍卫生间位于走廊右侧
      - 如需帮助请拉红色呼叫绳
      - 母婴室在洗手间的旁边
      - 便后请冲水并且洗手
  zh03:
    language: zh
    title: 安全出口
    lines:
      - 安全出口请保持通道畅通
      - 紧急情况下推动横杆开门
      - 集合地点在大楼前广场
      - 火灾时请勿使用电梯逃生
  zh04:
    language: zh
    title: 药品说明
    lines:
      - 每日早晚各服一次两片
      - 请用温水送服，不要嚼碎
      - 请勿超过说明书规定的剂量
      - 药品请放在儿童拿不到处
  zh05:
    language: zh
    title: 厨房
    lines:
      - 灶台表面很烫请勿触摸
      - 转动旋钮调节火力大小
      - 水壶用完以后请拔掉插头
      - 烤箱冷却以后再清洁
  zh06:
    language: zh
    title: 售票机
    lines:
      - 请先在屏幕上选择目的地
      - 投入硬币或者刷卡付款
      - 车票和零钱从下方取出
      - 如有疑问请联系工作人员
  zh07:
    language: zh
    title: 酒店房间
    lines:
      - 您的房间在二楼走廊尽头
      - 请插入房卡后再开门
      - 早餐供应时间到上午十点
      - 拨打零号联系前台服务
  zh08:
    language: zh
    title: 博物馆
    lines:
      - 欢迎用手轻轻触摸展品
      - 语音导览设备免费租用
      - 纪念品商店在入口旁边
      - 展厅内请勿饮食喧哗
  zh09:
    language: zh
    title: 公交车站
    lines:
      - 本站公交车每十分钟一班
      - 四路车开往市第一人民医院
      - 到站之前请按下车门铃
      - 老弱病残孕专座在车厢前部
  zh10:
    language: zh
    title: 药房
    lines:
      - 请在这里领取处方药品
      - 请在等候区等待叫号取药
      - 营业时间早上九点到六点
      - 用药问题请咨询值班药师
